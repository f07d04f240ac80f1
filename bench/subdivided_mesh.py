#!/usr/bin/env python3
"""Writes a binary PLY of an OBJ mesh with every triangle cut into N x N smaller ones in its own
plane: the same surface with N^2 times the triangles (the bunny's 69,451 at N = 12 give
10,000,944). The scale benchmarks use it to tell the cost of a mesh's size from the cost of its
shape: a height field's grazing rays travel far across it, the bunny's mostly leave at once.

    python3 bench/subdivided_mesh.py assets/stanford-bunny.obj 12 /tmp/bunny10m.ply

Each original triangle keeps its own copy of its edge vertices; neighbours compute them from the
same two ends, equal after rounding to f32 but for a rare last bit. Needs numpy. The same input and N give the same bytes.
"""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from large_mesh import write_ply  # noqa: E402


def read_obj(path):
    vs, fs = [], []
    for line in open(path):
        p = line.split()
        if not p:
            continue
        if p[0] == "v":
            vs.append([float(x) for x in p[1:4]])
        elif p[0] == "f":
            idx = [int(x.split("/")[0]) for x in p[1:]]
            idx = [i - 1 if i > 0 else len(vs) + i for i in idx]
            for k in range(1, len(idx) - 1):
                fs.append([idx[0], idx[k], idx[k + 1]])
    return np.array(vs, dtype=np.float64), np.array(fs, dtype=np.int64)


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    vs, fs = read_obj(sys.argv[1])
    n, path = int(sys.argv[2]), sys.argv[3]
    # Barycentric grid of one triangle: points (i, j) with i + j <= n.
    ij = np.array([(i, j) for i in range(n + 1) for j in range(n + 1 - i)], dtype=np.int64)
    index = {(i, j): k for k, (i, j) in enumerate(ij)}
    small = []
    for i in range(n):
        for j in range(n - i):
            small.append([index[(i, j)], index[(i + 1, j)], index[(i, j + 1)]])
            if i + j < n - 1:
                small.append([index[(i + 1, j)], index[(i + 1, j + 1)], index[(i, j + 1)]])
    small = np.array(small, dtype=np.int64)
    a, b, c = vs[fs[:, 0]], vs[fs[:, 1]], vs[fs[:, 2]]
    u = (ij[:, 0] / n)[None, :, None]
    v = (ij[:, 1] / n)[None, :, None]
    pts = a[:, None, :] * (1.0 - u - v) + b[:, None, :] * u + c[:, None, :] * v
    vertices = pts.reshape(-1, 3).astype(np.float32)
    per = len(ij)
    faces = (small[None, :, :] + (np.arange(len(fs)) * per)[:, None, None]).reshape(-1, 3)
    write_ply(path, vertices, faces, f"{sys.argv[1]} cut into {n}x{n}")
    print(f"{path}: {len(vertices)} vertices, {len(faces)} triangles")


if __name__ == "__main__":
    main()
