"""A batch of many assets three ways on one machine: `aokit batch` (one asset at a time, every
thread), Ray on a local cluster (one task per asset, `--cpus-per-task` threads each), and
`aokit batch --shard I/N` run N times; min–max over runs, and every output of the three
compared byte for byte. Usage: python bench/batch_ray.py [--assets 100] [--samples 64] [--runs 3]
(the command from target/release/aokit or $AOKIT_BIN; the package and Ray installed)."""

import argparse
import filecmp
import os
import pathlib
import shutil
import subprocess
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def library(folder: pathlib.Path, count: int):
    """`count` different OBJ files: the shipped spot, teapot and bunny, each copy moved by a
    different offset (different bytes, so different seeds and stamps)."""
    sources = [ROOT / "assets" / n for n in ("spot.obj", "teapot.obj", "stanford-bunny.obj")]
    texts = [s.read_text().splitlines() for s in sources]
    for k in range(count):
        lines = texts[k % len(texts)]
        dx = 0.001 * k
        out = []
        for line in lines:
            if line.startswith("v "):
                x, y, z = map(float, line.split()[1:4])
                line = f"v {x + dx:.6f} {y:.6f} {z:.6f}"
            out.append(line)
        (folder / f"asset{k:03}.obj").write_text("\n".join(out) + "\n")


def same_tree(a: pathlib.Path, b: pathlib.Path, skip=()):
    names = sorted(p.relative_to(a).as_posix() for p in a.rglob("*") if p.is_file())
    for n in names:
        if any(n.startswith(s) for s in skip):
            continue
        if not filecmp.cmp(a / n, b / n, shallow=False):
            return False, n
    return True, len(names)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--assets", type=int, default=100)
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--cpus-per-task", type=int, default=1)
    p.add_argument("--shards", type=int, default=2)
    a = p.parse_args()
    exe = os.environ.get("AOKIT_BIN", str(ROOT / "target" / "release" / "aokit"))
    import ray

    import aokit

    t = time.perf_counter()
    ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
    init_s = time.perf_counter() - t
    times = {"cli": [], "ray": [], "shards": []}
    with tempfile.TemporaryDirectory() as d:
        d = pathlib.Path(d)
        lib = d / "lib"
        lib.mkdir()
        library(lib, a.assets)
        for _ in range(a.runs):
            for k in ("cli", "ray", "shards"):
                shutil.rmtree(d / k, ignore_errors=True)
            t = time.perf_counter()
            subprocess.run([exe, "batch", lib, "-o", d / "cli", "--set", f"samples={a.samples}", "--quiet"], check=True)
            times["cli"].append(time.perf_counter() - t)
            t = time.perf_counter()
            s = aokit.batch(lib, d / "ray", ray=True, cpus_per_task=a.cpus_per_task, samples=a.samples)
            times["ray"].append(time.perf_counter() - t)
            assert s["baked"] == a.assets, s
            t = time.perf_counter()
            for i in range(a.shards):
                subprocess.run([exe, "batch", lib, "-o", d / "shards", "--set", f"samples={a.samples}",
                                "--shard", f"{i}/{a.shards}", "--quiet"], check=True)
            times["shards"].append(time.perf_counter() - t)
            ok_ray = same_tree(d / "cli", d / "ray")
            ok_shards = same_tree(d / "cli", d / "shards", skip=("summary",))
            print(f"ray == cli: {ok_ray}; shards == cli (outputs and stamps): {ok_shards}")
    rng = lambda xs: f"{min(xs):.2f}–{max(xs):.2f} s"  # noqa: E731
    print(f"{a.assets} assets at {a.samples} rays, {os.cpu_count()} cores; ray.init {init_s:.2f} s (not counted)")
    for k, xs in times.items():
        print(f"{k:7} {rng(xs)}")
    ratio = [c / r for c, r in zip(times["cli"], times["ray"])]
    print(f"cli / ray (each run's pair): {min(ratio):.2f}–{max(ratio):.2f}")


if __name__ == "__main__":
    main()
