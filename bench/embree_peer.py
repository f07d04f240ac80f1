#!/usr/bin/env python3
"""Peer runs with Intel Embree (PyPI `embreex`) for BENCHMARKS.md.

  rays   MESH.obj RAYS.bin        answer an aokit ray file with rtcOccluded1, 1 and 2 threads,
                                  robust and default mode; prints JSON (rays/s, occluded count)
  agree  BAKED.ply SAMPLES        an independent Embree AO estimate at the vertices of a PLY
                                  written by `aokit bake` (positions, normals, visibility), with
                                  its own cosine samples; prints mean difference and RMSE
                                  against the standard errors both estimates predict

Install: pip install embreex numpy
"""
import json
import sys
import threading
import time

import numpy as np
from embreex import rtcore_scene as rtcs
from embreex.mesh_construction import TriangleMesh


def load_obj(path):
    v, f = [], []
    with open(path) as fh:
        for line in fh:
            if line.startswith("v "):
                v.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                idx = [int(t.split("/")[0]) - 1 for t in line.split()[1:]]
                for k in range(1, len(idx) - 1):
                    f.append([idx[0], idx[k], idx[k + 1]])
    return np.array(v, dtype=np.float32), np.array(f, dtype=np.int32)


def make_scene(vertices, faces, robust):
    scene = rtcs.EmbreeScene(robust=robust)
    TriangleMesh(scene, vertices[faces])
    return scene


def occluded(scene, origins, dirs, tmax, threads):
    """Runs rtcOccluded1 over all rays, split across Python threads (embreex drops the GIL)."""
    parts = np.array_split(np.arange(len(origins)), threads)
    results = [None] * threads

    def work(i):
        sl = parts[i]
        results[i] = scene.run(origins[sl], dirs[sl], dists=tmax[sl], query="OCCLUDED")

    ts = [threading.Thread(target=work, args=(i,)) for i in range(threads)]
    t0 = time.perf_counter()
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    secs = time.perf_counter() - t0
    hits = sum(int(np.count_nonzero(np.asarray(r) != -1)) for r in results)
    return secs, hits


def read_rays(path):
    data = open(path, "rb").read()
    assert data[:8] == b"AORAYS01", "not an aokit ray file"
    n = int.from_bytes(data[8:16], "little")
    r = np.frombuffer(data, dtype="<f4", offset=16).reshape(n, 8)
    return (np.ascontiguousarray(r[:, 0:3]), np.ascontiguousarray(r[:, 3:6]), np.ascontiguousarray(r[:, 7]))


def cmd_rays(mesh, rays_path, repeat=5):
    v, f = load_obj(mesh)
    o, d, tmax = read_rays(rays_path)
    tmax = np.where(np.isinf(tmax), np.float32(3.0e38), tmax).astype(np.float32)
    out = {"rays": len(o)}
    for robust in (True, False):
        t0 = time.perf_counter()
        scene = make_scene(v, f, robust)
        # The build happens on the first query: time a single ray to include it.
        scene.run(o[:1], d[:1], dists=tmax[:1], query="OCCLUDED")
        build = time.perf_counter() - t0
        for threads in (1, 2):
            best, hits = None, None
            for _ in range(repeat):
                secs, hits = occluded(scene, o, d, tmax, threads)
                best = secs if best is None else min(best, secs)
            key = f"{'robust' if robust else 'default'}_{threads}t"
            out[key] = {"rays_per_s_best": len(o) / best, "occluded": hits, "seconds_best": best}
        out[f"{'robust' if robust else 'default'}_build_seconds"] = build
    print(json.dumps(out))


def read_baked_ply(path):
    data = open(path, "rb").read()
    head_end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:head_end].decode()
    nv = int(header.split("element vertex ")[1].split()[0])
    dt = np.dtype([("p", "<f4", 3), ("n", "<f4", 3), ("vis", "<f4"), ("rgb", "u1", 3)])
    verts = np.frombuffer(data, dtype=dt, count=nv, offset=head_end)
    return verts


def cmd_agree(baked, samples, mesh, aokit_samples):
    v, f = load_obj(mesh)
    verts = read_baked_ply(baked)
    used = np.linalg.norm(verts["n"], axis=1) > 0.5
    p = verts["p"][used].astype(np.float64)
    n = verts["n"][used].astype(np.float64)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    scene = make_scene(v, f, True)
    rng = np.random.default_rng(20261212)
    # Orthonormal frames (Duff et al.), computed independently of aokit's code.
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], 1)
    bb = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], 1)
    scale = np.max(np.abs(p), axis=1, keepdims=True)
    origin = p + n * (scale * 2.0 ** -17)
    open_count = np.zeros(len(p))
    chunk = 64
    t0 = time.perf_counter()
    for _ in range(samples // chunk):
        u1 = rng.random((len(p), chunk))
        u2 = rng.random((len(p), chunk))
        r = np.sqrt(u1)
        phi = 2 * np.pi * u2
        x, y, z = r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0, 1 - u1))
        d = x[..., None] * t[:, None, :] + y[..., None] * bb[:, None, :] + z[..., None] * n[:, None, :]
        o = np.repeat(origin[:, None, :], chunk, axis=1)
        d = d.reshape(-1, 3).astype(np.float32)
        o = o.reshape(-1, 3).astype(np.float32)
        tmax = np.full(len(o), 3.0e38, dtype=np.float32)
        half = len(o) // 2
        res = [None, None]

        def work(i, sl):
            res[i] = np.asarray(scene.run(o[sl], d[sl], dists=tmax[sl], query="OCCLUDED"))

        th = [threading.Thread(target=work, args=(0, slice(0, half))), threading.Thread(target=work, args=(1, slice(half, None)))]
        for x_ in th:
            x_.start()
        for x_ in th:
            x_.join()
        hit = np.concatenate(res) != -1
        open_count += (~hit).reshape(len(p), chunk).sum(1)
    secs = time.perf_counter() - t0
    total = (samples // chunk) * chunk
    ve = open_count / total
    va = verts["vis"][used].astype(np.float64)
    diff = va - ve
    se_e = np.sqrt(ve * (1 - ve) / (total - 1))
    se_a = np.sqrt(va * (1 - va) / (aokit_samples - 1))
    print(json.dumps({
        "vertices": int(used.sum()),
        "embree_samples": total,
        "aokit_samples": aokit_samples,
        "mean_difference": float(diff.mean()),
        "rmse_difference": float(np.sqrt((diff ** 2).mean())),
        "predicted_rmse": float(np.sqrt((se_e ** 2 + se_a ** 2).mean())),
        "embree_mean_visibility": float(ve.mean()),
        "aokit_mean_visibility": float(va.mean()),
        "embree_seconds": secs,
    }))


if __name__ == "__main__":
    if sys.argv[1] == "rays":
        cmd_rays(sys.argv[2], sys.argv[3])
    elif sys.argv[1] == "agree":
        cmd_agree(sys.argv[2], int(sys.argv[3]), sys.argv[4], int(sys.argv[5]))
    else:
        sys.exit(__doc__)
