"""The Ray path on a local cluster against the single-process `aokit batch`, byte for byte."""

import json
import os

import pytest

import aokit
from conftest import ASSETS, run_cli

# CI sets AOKIT_REQUIRE_RAY=1: there a missing Ray is a failure, not a skip.
if os.environ.get("AOKIT_REQUIRE_RAY"):
    import ray
else:
    ray = pytest.importorskip("ray")


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_batch_equals_the_command_byte_for_byte(tmp_path, cluster):
    lib = tmp_path / "lib"
    (lib / "props").mkdir(parents=True)
    (lib / "spot.obj").write_bytes((ASSETS / "spot.obj").read_bytes())
    (lib / "props" / "teapot.obj").write_bytes((ASSETS / "teapot.obj").read_bytes())
    (lib / "man.glb").write_bytes((ASSETS / "animated" / "CesiumMan.glb").read_bytes())
    (lib / "broken.obj").write_text("v 0 0 0\nf 1 2 3\n")
    manifest = lib / "batch.json"
    manifest.write_text(json.dumps({
        "aokit_batch": 1,
        "defaults": {"samples": 8},
        "assets": [
            "spot.obj",
            {"input": "spot.obj", "output": "spot-texture.png", "options": {"texture": 64}},
            "props/teapot.obj",
            "man.glb",
            "broken.obj",
        ],
    }))
    cli_out, ray_out = tmp_path / "cli", tmp_path / "ray"
    r = run_cli("batch", manifest, "-o", cli_out, "--quiet", check=False)
    assert r.returncode == 2, r.stderr  # broken.obj
    summary = aokit.batch(manifest, ray_out, ray=True)
    assert (summary["baked"], summary["failed"]) == (4, 1)
    listed = sorted(p.relative_to(cli_out).as_posix() for p in cli_out.rglob("*") if p.is_file())
    assert "summary.json" in listed and "props/teapot.ao.ply" in listed
    for rel in listed:
        assert (ray_out / rel).read_bytes() == (cli_out / rel).read_bytes(), rel
    # Shards on Ray are the command's shards.
    shard_out = tmp_path / "shard"
    aokit.batch(manifest, shard_out, ray=True, shard="1/2")
    run_cli("batch", manifest, "-o", tmp_path / "cli-shard", "--shard", "1/2", "--quiet")
    name = "summary.shard-1-of-2.json"
    assert (shard_out / name).read_bytes() == (tmp_path / "cli-shard" / name).read_bytes()


def test_python_m_aokit_ray_writes_what_the_command_writes(tmp_path, cluster):
    import subprocess
    import sys

    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "spot.obj").write_bytes((ASSETS / "spot.obj").read_bytes())
    (lib / "teapot.obj").write_bytes((ASSETS / "teapot.obj").read_bytes())
    cli_out, mod_out = tmp_path / "cli", tmp_path / "module"
    run_cli("batch", lib, "-o", cli_out, "--set", "samples=8", "--quiet")
    r = subprocess.run(
        [sys.executable, "-m", "aokit.ray", str(lib), str(mod_out), "--set", "samples=8", "--quiet"],
        capture_output=True, text=True,
    )
    assert r.returncode == 0, r.stderr
    for rel in ("summary.json", "spot.ao.ply", "teapot.ao.ply"):
        assert (mod_out / rel).read_bytes() == (cli_out / rel).read_bytes(), rel
    # A mistake in the options: exit 2 and the command's one line.
    r = subprocess.run(
        [sys.executable, "-m", "aokit.ray", str(lib), str(tmp_path / "none"), "--set", "sampels=8", "--quiet"],
        capture_output=True, text=True,
    )
    assert r.returncode == 2 and "unexpected argument '--sampels'" in r.stderr, r.stderr
