"""The Python package against the command on the same bake: `aokit bake` (process wall time and
its own --json figures) and `aokit.bake` (the call, and a whole `python -c` process), alternated,
min–max over runs. Usage: python bench/python_vs_cli.py [MESH] [--samples 256] [--runs 5]
(the command from target/release/aokit or $AOKIT_BIN; the package installed)."""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("mesh", nargs="?", default=str(ROOT / "assets" / "stanford-bunny.obj"))
    p.add_argument("--samples", type=int, default=256)
    p.add_argument("--runs", type=int, default=5)
    a = p.parse_args()
    exe = os.environ.get("AOKIT_BIN", str(ROOT / "target" / "release" / "aokit"))
    inner = (
        "import aokit, time, json, sys; m = aokit.load(sys.argv[1]); t = time.perf_counter(); "
        "v = aokit.bake(m.vertices, m.faces, samples=int(sys.argv[2])); "
        "print(json.dumps({'call_s': time.perf_counter() - t}))"
    )
    rows = {"cli_process_s": [], "cli_work_s": [], "py_process_s": [], "py_call_s": []}
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "out.ply")
        for _ in range(a.runs):
            t = time.perf_counter()
            r = subprocess.run([exe, "bake", a.mesh, "-o", out, "--samples", str(a.samples), "--json", "--quiet"],
                               capture_output=True, text=True, check=True)
            rows["cli_process_s"].append(time.perf_counter() - t)
            j = json.loads(r.stdout)
            rows["cli_work_s"].append(j["prepare_seconds"] + j["seconds"])
            t = time.perf_counter()
            r = subprocess.run([sys.executable, "-c", inner, a.mesh, str(a.samples)],
                               capture_output=True, text=True, check=True)
            rows["py_process_s"].append(time.perf_counter() - t)
            rows["py_call_s"].append(json.loads(r.stdout)["call_s"])
    rng = lambda xs: f"{min(xs):.3f}–{max(xs):.3f}"  # noqa: E731
    for k, xs in rows.items():
        print(f"{k:14} {rng(xs)} s")
    # The ratio of each run's pair (they ran back to back), as a range.
    call = [p / c for p, c in zip(rows["py_call_s"], rows["cli_work_s"])]
    proc = [p / c for p, c in zip(rows["py_process_s"], rows["cli_process_s"])]
    med = lambda xs: sorted(xs)[len(xs) // 2]  # noqa: E731
    print(f"aokit.bake call / bake's prepare+rays: {min(call):.3f}–{max(call):.3f} (median {med(call):.3f})")
    print(f"python process / aokit process:        {min(proc):.3f}–{max(proc):.3f} (median {med(proc):.3f})")


if __name__ == "__main__":
    main()
