#!/usr/bin/env python3
"""Writes a skinned GLB with every triangle of every primitive cut into four at its edges'
midpoints, LEVELS times: the same character (nodes, skins, animations, materials) with about
4^LEVELS times the triangles, for the character benchmarks that need more vertices than the
assets at hand have (a 3,014-vertex character at LEVELS = 2 has 41,608).

    python3 bench/subdivide_character.py IN.glb LEVELS OUT.glb

A midpoint is shared by the triangles on either side of its edge, so the surface stays as
connected as it was. Its attributes are the mean of the edge's ends (normals renormalized); its
skin influences are the union of the ends' joints at the mean weights, the four largest kept
and renormalized. Morph targets are dropped (aokit ignores them). Needs numpy. The same input
and LEVELS give the same bytes.
"""
import json
import struct
import sys

import numpy as np

COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
              5126: np.float32}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def read_glb(path):
    data = open(path, "rb").read()
    magic, _, _ = struct.unpack_from("<III", data, 0)
    assert magic == 0x46546C67, f"{path}: not a GLB"
    offset, doc, binary = 12, None, b""
    while offset < len(data):
        length, kind = struct.unpack_from("<II", data, offset)
        chunk = data[offset + 8:offset + 8 + length]
        if kind == 0x4E4F534A:
            doc = json.loads(chunk)
        elif kind == 0x004E4942:
            binary = chunk
        offset += 8 + length
    return doc, bytearray(binary)


def read_accessor(doc, binary, index):
    acc = doc["accessors"][index]
    dtype = np.dtype(COMPONENTS[acc["componentType"]])
    width = WIDTH[acc["type"]]
    count = acc["count"]
    view = doc["bufferViews"][acc["bufferView"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    stride = view.get("byteStride", dtype.itemsize * width)
    rows = [np.frombuffer(binary, dtype, width, start + i * stride) for i in range(count)]
    out = np.array(rows).reshape(count, width)
    if acc.get("normalized"):
        out = out.astype(np.float64) / np.iinfo(dtype).max
    return out


def append(doc, binary, array, kind, component, target=None):
    """Appends `array` as a new accessor (tightly packed, 4-byte aligned) and returns its index."""
    while len(binary) % 4:
        binary.append(0)
    raw = np.ascontiguousarray(array, dtype=COMPONENTS[component]).tobytes()
    view = {"buffer": 0, "byteOffset": len(binary), "byteLength": len(raw)}
    if target is not None:
        view["target"] = target
    doc["bufferViews"].append(view)
    binary.extend(raw)
    acc = {"bufferView": len(doc["bufferViews"]) - 1, "componentType": component,
           "count": int(array.shape[0]), "type": kind}
    doc["accessors"].append(acc)
    return len(doc["accessors"]) - 1


def merge_influences(j0, w0, j1, w1):
    """The union of two vertices' joints at the mean weights, the four largest, renormalized."""
    weights = {}
    for j, w in zip(np.concatenate([j0, j1]), np.concatenate([w0, w1]) * 0.5):
        if w > 0:
            weights[int(j)] = weights.get(int(j), 0.0) + float(w)
    top = sorted(weights.items(), key=lambda kv: (-kv[1], kv[0]))[:4]
    total = sum(w for _, w in top) or 1.0
    joints = [j for j, _ in top] + [0] * (4 - len(top))
    ws = [w / total for _, w in top] + [0.0] * (4 - len(top))
    return joints, ws


def subdivide(triangles, attributes):
    """One midpoint subdivision: new triangles and attributes (dict name -> array)."""
    edges = {}
    n = next(iter(attributes.values())).shape[0]
    pairs = []
    for t in triangles:
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            key = (min(a, b), max(a, b))
            if key not in edges:
                edges[key] = n + len(pairs)
                pairs.append(key)
    pairs = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    out = {}
    for name, values in attributes.items():
        if name == "JOINTS_0":
            continue
        if name == "WEIGHTS_0":
            joints = attributes["JOINTS_0"]
            new_j, new_w = [], []
            for a, b in pairs:
                j, w = merge_influences(joints[a], values[a], joints[b], values[b])
                new_j.append(j)
                new_w.append(w)
            out["JOINTS_0"] = np.concatenate([joints, np.array(new_j, dtype=joints.dtype)])
            out["WEIGHTS_0"] = np.concatenate([values, np.array(new_w, dtype=np.float64)])
            continue
        mid = 0.5 * (values[pairs[:, 0]].astype(np.float64) + values[pairs[:, 1]])
        if name == "NORMAL":
            mid /= np.maximum(np.linalg.norm(mid, axis=1, keepdims=True), 1e-12)
        out[name] = np.concatenate([values.astype(np.float64), mid])
    new = []
    for t in triangles:
        a, b, c = int(t[0]), int(t[1]), int(t[2])
        ab, bc, ca = (edges[(min(x, y), max(x, y))] for x, y in ((a, b), (b, c), (c, a)))
        new += [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
    return np.array(new, dtype=np.int64), out


def main():
    if len(sys.argv) != 4:
        sys.exit("usage: subdivide_character.py IN.glb LEVELS OUT.glb")
    source, levels, target = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    doc, binary = read_glb(source)
    vertices = 0
    for mesh in doc["meshes"]:
        for prim in mesh["primitives"]:
            if prim.get("mode", 4) != 4 or "indices" not in prim:
                sys.exit(f"{source}: only indexed triangle primitives are handled")
            tris = read_accessor(doc, binary, prim["indices"]).reshape(-1, 3).astype(np.int64)
            attrs = {name: read_accessor(doc, binary, i) for name, i in prim["attributes"].items()}
            if "WEIGHTS_0" in attrs:
                attrs["WEIGHTS_0"] = attrs["WEIGHTS_0"].astype(np.float64)
            for _ in range(levels):
                tris, attrs = subdivide(tris, attrs)
            vertices += attrs["POSITION"].shape[0]
            new_attributes = {}
            for name, values in attrs.items():
                kind = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}[values.shape[1]]
                component = 5123 if name == "JOINTS_0" else 5126
                i = append(doc, binary, values, kind, component, 34962)
                if name == "POSITION":
                    doc["accessors"][i]["min"] = values.min(axis=0).astype(np.float32).tolist()
                    doc["accessors"][i]["max"] = values.max(axis=0).astype(np.float32).tolist()
                new_attributes[name] = i
            prim["attributes"] = new_attributes
            prim["indices"] = append(doc, binary, tris.reshape(-1, 1), "SCALAR", 5125, 34963)
            prim.pop("targets", None)
        mesh.pop("weights", None)
    doc["buffers"] = [{"byteLength": len(binary)}]
    text = json.dumps(doc, separators=(",", ":"), sort_keys=True).encode()
    text += b" " * (-len(text) % 4)
    while len(binary) % 4:
        binary.append(0)
    total = 12 + 8 + len(text) + 8 + len(binary)
    with open(target, "wb") as f:
        f.write(struct.pack("<III", 0x46546C67, 2, total))
        f.write(struct.pack("<II", len(text), 0x4E4F534A) + text)
        f.write(struct.pack("<II", len(binary), 0x004E4942) + bytes(binary))
    print(f"{target}: {vertices} vertices")


if __name__ == "__main__":
    main()
