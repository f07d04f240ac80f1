"""Shared fixtures: the `aokit` command the package is checked against, the shipped assets,
and a reader of aokit's binary PLY."""

import os
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
ASSETS = ROOT / "assets"


def aokit_bin() -> str:
    """The command built from this repository (`cargo test --workspace --release` builds it),
    or $AOKIT_BIN."""
    path = os.environ.get("AOKIT_BIN") or str(ROOT / "target" / "release" / "aokit")
    if not os.path.exists(path):
        raise RuntimeError(f"{path}: the aokit command is not built (cargo build --release, or set AOKIT_BIN)")
    return path


def run_cli(*args, check=True):
    r = subprocess.run([aokit_bin(), *map(str, args)], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"aokit {' '.join(map(str, args))}: exit {r.returncode}: {r.stderr}")
    return r


def read_ply(path) -> dict:
    """The vertex properties of a binary little-endian PLY that aokit wrote, by name."""
    data = pathlib.Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    fields, count, in_vertex = [], 0, False
    types = {"float": "<f4", "uchar": "u1", "int": "<i4"}
    for line in header:
        w = line.split()
        if w[:2] == ["element", "vertex"]:
            count, in_vertex = int(w[2]), True
        elif w[:1] == ["element"]:
            in_vertex = False
        elif w[:1] == ["property"] and in_vertex:
            fields.append((w[2], types[w[1]]))
    return np.frombuffer(data, dtype=np.dtype(fields), count=count, offset=end)


@pytest.fixture
def bunny():
    return ASSETS / "stanford-bunny.obj"


@pytest.fixture
def spot():
    return ASSETS / "spot.obj"
