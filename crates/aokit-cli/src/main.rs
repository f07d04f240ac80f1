//! The `aokit` command: bake, render and compare ambient occlusion (see the `aokit_cli` library).

fn main() -> std::process::ExitCode {
    aokit_cli::main()
}
