#!/usr/bin/env python3
"""MeshLab's depth-map ambient occlusion (the light-sphere algorithm) as a peer, via PyMeshLab.

  meshlab_peer.py MESH.obj VIEWS DEPTHTEX BAKED_REFERENCE.ply [REPEAT]

Runs `compute_scalar_ambient_occlusion_gpu` (per vertex, VIEWS directions, DEPTHTEX² depth
maps) REPEAT times, timing each call, then judges its per-vertex values against an aokit
reference PLY of the same mesh (`aokit bake MESH --samples N -o REF.ply`, float visibility).
MeshLab stores a quality per vertex whose scale is its own; the script reports the RMSE both
raw and after the least-squares scale that best maps it onto visibility, and says which.
Prints one JSON line.

The filter needs an OpenGL context. On a machine without a display or GPU it runs under Xvfb
with Mesa's llvmpipe (a software rasterizer on the CPU cores); PyMeshLab's wheel ships no Qt
platform plugins, so they come from the PyPI wheel PyQt5-Qt5==5.15.2 (the same Qt version):
  bench/meshlab.sh sets this up.
"""
import json
import sys
import time

import numpy as np
import pymeshlab


def read_baked_ply(path):
    data = open(path, "rb").read()
    head_end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:head_end].decode()
    nv = int(header.split("element vertex ")[1].split()[0])
    dt = np.dtype([("p", "<f4", 3), ("n", "<f4", 3), ("vis", "<f4"), ("rgb", "u1", 3)])
    return np.frombuffer(data, dtype=dt, count=nv, offset=head_end)


def main():
    mesh, views, tex, ref_path = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    repeat = int(sys.argv[5]) if len(sys.argv) > 5 else 3
    ref = read_baked_ply(ref_path)
    times = []
    q = None
    for _ in range(repeat):
        ms = pymeshlab.MeshSet()
        ms.load_new_mesh(mesh)
        t = time.perf_counter()
        ms.compute_scalar_ambient_occlusion_gpu(
            occmode="per-Vertex", reqviews=views, depthtexsize=tex, usegpu=False
        )
        times.append(time.perf_counter() - t)
        m = ms.current_mesh()
        q = m.vertex_scalar_array()
        positions = m.vertex_matrix()
    out = {"views": views, "depthtexsize": tex, "seconds": times, "vertices": int(len(q))}
    if len(q) == len(ref):
        # Match vertices by position too, in case the importer reordered them.
        same = np.abs(positions - ref["p"]).max()
        out["max_position_difference"] = float(same)
        vis = ref["vis"].astype(np.float64)
        used = np.linalg.norm(ref["n"], axis=1) > 0
        qv = q[used].astype(np.float64)
        rv = vis[used]
        out["rmse_raw"] = float(np.sqrt(np.mean((qv - rv) ** 2)))
        scale = float(np.dot(qv, rv) / np.dot(qv, qv))
        out["scale"] = scale
        out["rmse_scaled"] = float(np.sqrt(np.mean((qv * scale - rv) ** 2)))
        out["quality_range"] = [float(q.min()), float(q.max())]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
