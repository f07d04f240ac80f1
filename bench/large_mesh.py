#!/usr/bin/env python3
"""Writes a large binary PLY for the scale benchmarks: a rippled height field of N x N vertices
(2 (N-1)^2 triangles; N = 2237 gives 10,000,000), with ridges and pits so that AO is far from 1.

    python3 bench/large_mesh.py 2237 /tmp/terrain10m.ply [--ascii] [--big-endian] [--shuffle]

`--shuffle` permutes the vertices and the faces (a fixed seed), as some scanners and converters
leave them: the same surface with no spatial order in the file. Needs numpy. The same N and
options give the same bytes.
"""
import sys

import numpy as np


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    if len(args) != 2:
        sys.exit(__doc__)
    n, path = int(args[0]), args[1]
    big = "--big-endian" in sys.argv
    ascii_ = "--ascii" in sys.argv
    u = np.linspace(-1.0, 1.0, n, dtype=np.float64)
    x, y = np.meshgrid(u, u)
    z = 0.08 * np.sin(9.0 * x) * np.cos(7.0 * y) + 0.03 * np.sin(31.0 * x + 17.0 * y)
    vertices = np.stack([x, z, y], axis=-1).reshape(-1, 3).astype(np.float32)
    i = np.arange(n - 1)
    a = (i[:, None] * n + i[None, :]).reshape(-1)
    quads = np.stack([a, a + n, a + 1, a + 1, a + n, a + n + 1], axis=-1).reshape(-1, 3)
    faces = quads.astype(np.int32)
    if "--shuffle" in sys.argv:
        rng = np.random.default_rng(7)
        perm = rng.permutation(len(vertices))
        inverse = np.empty_like(perm)
        inverse[perm] = np.arange(len(perm))
        vertices = vertices[perm]
        faces = inverse[faces][rng.permutation(len(faces))].astype(np.int32)
    write_ply(path, vertices, faces, f"rippled height field, {n} x {n}", ascii_, big)


def write_ply(path, vertices, faces, comment, ascii_=False, big=False):
    """Writes float32 `vertices` (n x 3) and int `faces` (m x 3) as a PLY file."""
    fmt = "ascii" if ascii_ else ("binary_big_endian" if big else "binary_little_endian")
    header = (
        f"ply\nformat {fmt} 1.0\ncomment {comment}\n"
        f"element vertex {len(vertices)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode())
        if ascii_:
            np.savetxt(f, vertices, fmt="%.7g")
            np.savetxt(f, np.hstack([np.full((len(faces), 1), 3), faces]), fmt="%d")
            return
        order = ">" if big else "<"
        f.write(vertices.astype(order + "f4").tobytes())
        rows = np.zeros(len(faces), dtype=[("n", "u1"), ("i", order + "i4", 3)])
        rows["n"] = 3
        rows["i"] = faces
        f.write(rows.tobytes())

if __name__ == "__main__":
    main()
