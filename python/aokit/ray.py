"""Batch baking across machines on Ray: ``aokit.batch(manifest, out_dir, ray=True)`` or
``python -m aokit.ray MANIFEST OUT_DIR``.

The driver plans the run (the manifest's assets, every option checked before any work) as
``aokit batch`` does; each asset is a Ray task that bakes it through the same code; the driver
writes the summary. Outputs and ``summary.json`` are byte-identical to ``aokit batch``'s: seeds
derive from each input's bytes, and nothing in the summary depends on where or when a task ran.

On a real cluster every node must see the manifest, the inputs and ``out_dir`` under the same
paths (a shared file system: NFS, Lustre, a mounted bucket) and have this package installed:
start the cluster (``ray start --head`` on one node, ``ray start --address HEAD:6379`` on the
others), then run ``python -m aokit.ray MANIFEST OUT_DIR --address auto`` on the head node.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Optional

from . import _aokit, _plan


def _remote_bake(asset: str, out_dir: str, force: bool, threads: int) -> str:
    from aokit import _aokit as native  # imported on the worker

    return native.batch_asset(asset, out_dir, force, threads)


def batch(
    manifest,
    out_dir,
    *,
    shard: Optional[str] = None,
    seed: Optional[int] = None,
    force: bool = False,
    cpus_per_task: int = 1,
    progress: bool = False,
    **defaults,
) -> dict:
    """The assets of ``manifest`` (a batch manifest or a folder) as Ray tasks of
    ``cpus_per_task`` cores each, on the cluster ``ray.init()`` reaches (a local one, started
    here, when none is running); returns the summary, as written to ``out_dir``."""
    import ray

    if cpus_per_task < 1:
        raise ValueError("cpus_per_task must be at least 1")
    if not ray.is_initialized():
        ray.init()
    out = os.path.abspath(os.fspath(out_dir))
    plan = _plan(manifest, out, defaults, seed, shard)
    task = ray.remote(num_cpus=cpus_per_task)(_remote_bake)
    pending = {
        task.remote(json.dumps(a), out, force, cpus_per_task): k for k, a in enumerate(plan["assets"])
    }
    results = [None] * len(pending)
    done = 0
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            k = pending.pop(ref)
            results[k] = ray.get(ref)
            done += 1
            if progress:
                r = json.loads(results[k])
                print(f"[{done}/{len(results)}] {plan['assets'][k]['input']}: {r['status']}", file=sys.stderr)
    return json.loads(_aokit.batch_summary(json.dumps(plan), results, out))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m aokit.ray", description=__doc__.split("\n\n")[0])
    p.add_argument("manifest", help="a batch manifest (.json) or a folder of meshes")
    p.add_argument("out_dir")
    p.add_argument("--address", help="the Ray cluster (default: a local one; 'auto' finds a running one)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="an aokit bake option for every asset")
    p.add_argument("--seed", type=int)
    p.add_argument("--shard", help="I/N: one shard of the assets")
    p.add_argument("--force", action="store_true")
    p.add_argument("--cpus-per-task", type=int, default=1)
    p.add_argument("--quiet", action="store_true")
    a = p.parse_args(argv)
    import ray

    ray.init(address=a.address)
    defaults = {}
    for s in a.set:
        k, sep, v = s.partition("=")
        if not sep:
            p.error(f"--set '{s}': expected NAME=VALUE")
        defaults[k] = v
    try:
        summary = batch(
            a.manifest, a.out_dir, shard=a.shard, seed=a.seed, force=a.force,
            cpus_per_task=a.cpus_per_task, progress=not a.quiet, **defaults,
        )
    except _aokit.AokitError as e:
        print(f"aokit: error: {e}", file=sys.stderr)
        return 2
    if not a.quiet:
        print(
            f"{len(summary['assets'])} asset(s): {summary['baked']} baked, {summary['current']} current, "
            f"{summary['failed']} failed",
            file=sys.stderr,
        )
    return 2 if summary["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
