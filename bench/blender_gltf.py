#!/usr/bin/env python3
"""Reads a GLB that `aokit bake IN.glb -o OUT.glb` wrote (the input's document kept, AO added per
primitive) with Blender's own glTF importer (PyPI `bpy`) and checks what Blender made of it: the
armatures (skins), actions (animations) and materials it created, and the vertex colours it
holds against the file's own `COLOR_0` values, corner by corner (Blender keeps colours per face
corner; compared as sorted lists, so no vertex mapping is needed).

  python3 bench/blender_gltf.py KEPT.glb [--expect-armatures N] [--expect-actions N]

Blender stores imported float colours as 8-bit sRGB ('BYTE_COLOR') and gives them back linear:
the largest difference is 8-bit rounding (below 0.01 near 1). Prints JSON; exits 1 when an
expectation fails or the largest difference exceeds 0.02.
"""
import json
import struct
import sys

import bpy

args = sys.argv[1:]
path = args[0]
expect = {"armatures": 0, "actions": 0}
for k in range(1, len(args) - 1, 2):
    expect[args[k].removeprefix("--expect-")] = int(args[k + 1])

# The file's COLOR_0 per triangle corner, from the GLB itself.
data = open(path, "rb").read()
json_len = struct.unpack_from("<I", data, 12)[0]
doc = json.loads(data[20 : 20 + json_len])
bin_at = 20 + json_len + 8
width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def read(acc_index, fmt):
    acc = doc["accessors"][acc_index]
    view = doc["bufferViews"][acc["bufferView"]]
    n, w = acc["count"], width[acc["type"]]
    size = struct.calcsize("<" + fmt)
    stride = view.get("byteStride", size * w)
    at = bin_at + view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    return [struct.unpack_from("<" + fmt * w, data, at + i * stride) for i in range(n)]


expected = []
for mesh in doc["meshes"]:
    for prim in mesh["primitives"]:
        if "COLOR_0" not in prim["attributes"] or prim.get("mode", 4) != 4:
            continue
        colours = read(prim["attributes"]["COLOR_0"], "f")
        if "indices" in prim:
            kind = {5121: "B", 5123: "H", 5125: "I"}[doc["accessors"][prim["indices"]]["componentType"]]
            corners = [i for (i,) in read(prim["indices"], kind)]
        else:
            corners = range(len(colours))
        expected.extend(colours[i][0] for i in corners)

bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=path)
got = []
for obj in bpy.data.objects:
    if obj.type == "MESH" and obj.data.color_attributes:
        attr = obj.data.color_attributes[0]
        if attr.domain == "CORNER":
            got.extend(c.color[0] for c in attr.data)
        else:
            got.extend(attr.data[l.vertex_index].color[0] for l in obj.data.loops)
expected.sort()
got.sort()
armatures = sum(o.type == "ARMATURE" for o in bpy.data.objects)
result = {
    "corners": len(got),
    "file_corners": len(expected),
    "armatures": armatures,
    "actions": len(bpy.data.actions),
    "materials": len(bpy.data.materials),
    "images": len(bpy.data.images),
}
ok = len(got) == len(expected) and len(got) > 0
if ok:
    diffs = [abs(a - b) for a, b in zip(got, expected)]
    result["max_abs_diff"] = max(diffs)
    result["mean_abs_diff"] = sum(diffs) / len(diffs)
    ok = result["max_abs_diff"] <= 0.02
ok = ok and armatures >= expect["armatures"] and result["actions"] >= expect["actions"]
result["ok"] = ok
print(json.dumps(result))
sys.exit(0 if ok else 1)
