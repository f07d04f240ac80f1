"""Writes glTF scenes of several meshes standing on a ground plane, as an artist assembles them:
one node per object (translation, rotation, scale), the ground a two-triangle quad that occludes
like everything else (no aokit extras). Used by bench/ground_scenes.sh.

    python3 bench/ground_scenes.py OUT_DIR

contact-t0.glb, contact-t2.glb: the objects of assets/scenes/contact.json posed at t = 0 and at
t = 2 s (the closest contacts).
tabletop.glb: the teapot, spot, the bunny, a box and a ball, placed by their bounds (bottoms on
the ground), a layout no default was chosen on; tabletop-cut100.glb and tabletop-cut400.glb: the
same with the ground cut into 100 x 100 or 400 x 400 quads (20,000 or 320,000 triangles), as a
subdivided plane comes out of a modelling tool.
workshop.glb: a wall, a table (a slab on four legs), two stacked crates and a third turned one,
with the teapot on the table and the bunny and spot on the ground among them: ten boxes that
occlude in closed form, a layout nothing was chosen on.
"""
import json, math, struct, sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def read_obj(path):
    pos, tris = [], []
    for line in open(path, encoding="utf-8", errors="replace"):
        p = line.split()
        if not p:
            continue
        if p[0] == "v":
            pos.append([float(x) for x in p[1:4]])
        elif p[0] == "f":
            idx = [int(q.split("/")[0]) for q in p[1:]]
            idx = [i - 1 if i > 0 else len(pos) + i for i in idx]
            for k in range(1, len(idx) - 1):
                tris.append([idx[0], idx[k], idx[k + 1]])
    pos, tris = np.array(pos, np.float32), np.array(tris, np.uint32)
    used = np.unique(tris)
    remap = np.full(len(pos), 0, np.uint32)
    remap[used] = np.arange(len(used), dtype=np.uint32)
    return pos[used], remap[tris]


def box(size):
    hx, hy, hz = size[0] / 2, size[1], size[2] / 2
    pos, tris = [], []
    for axis in range(3):
        for sign in (-1, 1):
            n = np.zeros(3); n[axis] = sign
            u = np.zeros(3); u[(axis + 1) % 3] = 1
            v = np.cross(n, u)
            base = len(pos)
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                q = n + a * u + b * v
                pos.append([q[0] * hx, (q[1] + 1) / 2 * hy, q[2] * hz])
            tris += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return np.array(pos, np.float32), np.array(tris, np.uint32)


def sphere(r, rings=24, segments=48):
    pos, tris = [], []
    for i in range(rings + 1):
        t = math.pi * i / rings
        for j in range(segments + 1):
            p = 2 * math.pi * j / segments
            pos.append([r * math.sin(t) * math.cos(p), r * math.cos(t), r * math.sin(t) * math.sin(p)])
    w = segments + 1
    for i in range(rings):
        for j in range(segments):
            a, b = i * w + j, i * w + j + 1
            c, d = a + w, b + w
            if i > 0:
                tris.append([a, b, c])
            if i < rings - 1:
                tris.append([b, d, c])
    return np.array(pos, np.float32), np.array(tris, np.uint32)


def ground(size, cuts=1):
    """A square of side `size` in y = 0, cut into cuts x cuts quads (two triangles each)."""
    h = size / 2
    if cuts == 1:
        pos = np.array([[-h, 0, -h], [h, 0, -h], [h, 0, h], [-h, 0, h]], np.float32)
        return pos, np.array([[0, 2, 1], [0, 3, 2]], np.uint32)
    t = np.linspace(-h, h, cuts + 1, dtype=np.float32)
    x, z = np.meshgrid(t, t)
    pos = np.stack([x, np.zeros_like(x), z], axis=-1).reshape(-1, 3)
    i = np.arange(cuts)
    a = (i[:, None] * (cuts + 1) + i[None, :]).reshape(-1)
    b, c, d = a + 1, a + cuts + 2, a + cuts + 1
    tris = np.concatenate([np.stack([a, c, b], -1), np.stack([a, d, c], -1)])
    return pos, tris.astype(np.uint32)


def yaw(deg):
    a = math.radians(deg) / 2
    return [0.0, math.sin(a), 0.0, math.cos(a)]


def write_glb(path, objects):
    """objects: (name, (positions, triangles), node fields)"""
    bin_, views, accessors, meshes, nodes = bytearray(), [], [], [], []

    def add(data, target):
        while len(bin_) % 4:
            bin_.append(0)
        views.append({"buffer": 0, "byteOffset": len(bin_), "byteLength": data.nbytes, "target": target})
        bin_.extend(data.tobytes())
        return len(views) - 1

    for name, (pos, tris), node in objects:
        pv = add(pos.astype(np.float32), 34962)
        accessors.append({"bufferView": pv, "componentType": 5126, "count": len(pos), "type": "VEC3",
                          "min": pos.min(0).tolist(), "max": pos.max(0).tolist()})
        iv = add(tris.astype(np.uint32).ravel(), 34963)
        accessors.append({"bufferView": iv, "componentType": 5125, "count": tris.size, "type": "SCALAR"})
        meshes.append({"name": name, "primitives": [{"attributes": {"POSITION": len(accessors) - 2},
                                                      "indices": len(accessors) - 1}]})
        nodes.append(dict(name=name, mesh=len(meshes) - 1, **node))
    while len(bin_) % 4:
        bin_.append(0)
    doc = {"asset": {"version": "2.0", "generator": "aokit bench/ground_scenes.py"}, "scene": 0,
           "scenes": [{"nodes": list(range(len(nodes)))}], "nodes": nodes, "meshes": meshes,
           "accessors": accessors, "bufferViews": views, "buffers": [{"byteLength": len(bin_)}]}
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    out = struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(js) + 8 + len(bin_))
    out += struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(bin_), 0x004E4942) + bin_
    Path(path).write_bytes(out)


def standing(mesh, height, x, z, deg=0.0):
    """Node fields that scale `mesh` to `height` and stand its bottom on y = 0 at (x, z)."""
    pos = mesh[0]
    lo, hi = pos.min(0), pos.max(0)
    s = height / float(hi[1] - lo[1])
    c = [float(v) for v in (lo + hi) / 2]
    q = yaw(deg)
    # Rotation about y keeps the bottom at y = 0; centre the bounds' middle over (x, z).
    a = math.radians(deg)
    cx, cz = c[0] * s, c[2] * s
    rx, rz = cx * math.cos(a) + cz * math.sin(a), -cx * math.sin(a) + cz * math.cos(a)
    return {"scale": [s, s, s], "rotation": q, "translation": [x - rx, -float(lo[1]) * s, z - rz]}


def main():
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    bunny = read_obj(ROOT / "assets/stanford-bunny.obj")
    spot = read_obj(ROOT / "assets/spot.obj")
    teapot = read_obj(ROOT / "assets/teapot.obj")
    write_glb(out / "contact-t0.glb", [
        ("ground", ground(5.0), {}),
        ("bunny", bunny, {"scale": [6.5] * 3, "translation": [-0.6, -0.214, 0.0]}),
        ("spot", spot, {"scale": [0.6] * 3, "rotation": yaw(-90), "translation": [1.8, 0.442, 0.0]}),
        ("crate", box([0.4, 0.4, 0.4]), {"translation": [-0.5, 0.0, 1.4]}),
        ("ball", sphere(0.3), {"translation": [0.3, 1.0, -0.9]}),
    ])
    write_glb(out / "contact-t2.glb", [
        ("ground", ground(5.0), {}),
        ("bunny", bunny, {"scale": [6.5] * 3, "translation": [-0.6, -0.214, 0.0]}),
        ("spot", spot, {"scale": [0.6] * 3, "rotation": yaw(-60), "translation": [0.55, 0.442, 0.05]}),
        ("crate", box([0.4, 0.4, 0.4]), {"rotation": yaw(25), "translation": [-0.45, 0.0, 0.62]}),
        ("ball", sphere(0.3), {"translation": [0.3, 0.3, -0.9]}),
    ])
    def lifted(node, dy):
        node["translation"][1] += dy
        return node

    legs = [("leg%d" % k, box([0.08, 0.5, 0.08]), {"translation": [0.9 + sx * 0.6, 0.0, 0.2 + sz * 0.3]})
            for k, (sx, sz) in enumerate([(-1, -1), (1, -1), (-1, 1), (1, 1)])]
    write_glb(out / "workshop.glb", [
        ("ground", ground(6.0), {}),
        ("wall", box([3.5, 1.2, 0.15]), {"translation": [0.0, 0.0, -1.4]}),
        ("table", box([1.4, 0.08, 0.8]), {"translation": [0.9, 0.5, 0.2]}),
        *legs,
        ("crate", box([0.5, 0.5, 0.5]), {"rotation": yaw(15), "translation": [-1.2, 0.0, 0.3]}),
        ("small-crate", box([0.35, 0.35, 0.35]), {"rotation": yaw(-20), "translation": [-1.2, 0.5, 0.3]}),
        ("turned-crate", box([0.4, 0.3, 0.6]), {"rotation": yaw(40), "translation": [0.2, 0.0, 1.2]}),
        ("teapot", teapot, lifted(standing(teapot, 0.4, 0.9, 0.2, 30), 0.58)),
        ("bunny", bunny, standing(bunny, 0.6, -0.4, 0.7, 40)),
        ("spot", spot, standing(spot, 0.7, -0.6, -0.8, -25)),
    ])
    for name, cuts in [("tabletop", 1), ("tabletop-cut100", 100), ("tabletop-cut400", 400)]:
        write_glb(out / f"{name}.glb", [
            ("ground", ground(6.0, cuts), {}),
            ("teapot", teapot, standing(teapot, 0.8, 0.0, 0.0, 20)),
            ("spot", spot, standing(spot, 0.7, 1.1, 0.4, 35)),
            ("bunny", bunny, standing(bunny, 0.6, -1.0, 0.3, -30)),
            ("box", box([0.5, 0.5, 0.5]), {"rotation": yaw(20), "translation": [0.15, 0.0, -1.0]}),
            ("ball", sphere(0.25), {"translation": [1.0, 0.25, -0.75]}),
        ])


if __name__ == "__main__":
    main()
