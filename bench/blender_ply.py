#!/usr/bin/env python3
"""Reads a PLY that `aokit bake` wrote with Blender's own PLY importer (PyPI `bpy`) and checks
that the vertex colours Blender decodes equal the linear `visibility` floats of the same file.

  python3 bench/blender_ply.py BAKED.ply

Blender treats 8-bit PLY vertex colours as sRGB (`import_colors='SRGB'`, its default) and stores
them linear; aokit writes them sRGB-encoded for that reason. Prints JSON: the vertex count, the
largest and mean absolute difference (8-bit rounding: at most about 0.01 near 1, less below), and
exits 1 when the largest exceeds 0.02 (a linear-encoded file gives about 0.29 at 0.5).
"""
import json
import struct
import sys

import bpy

path = sys.argv[1]
# The floats, from the file itself (aokit's layout: x y z nx ny nz visibility, r g b bytes).
data = open(path, "rb").read()
end = data.index(b"end_header\n") + len(b"end_header\n")
header = data[:end].decode()
n = int(next(l for l in header.splitlines() if l.startswith("element vertex")).split()[2])
floats = [struct.unpack_from("<f", data, end + i * 31 + 24)[0] for i in range(n)]

bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.ply_import(filepath=path, import_colors="SRGB")
mesh = bpy.context.selected_objects[0].data
attr = mesh.color_attributes[0]
# Blender may merge nothing here (aokit's PLY vertices are the file's), but map by index anyway.
colours = [attr.data[i].color[0] for i in range(len(attr.data))]
assert len(colours) == n, (len(colours), n)
diffs = [abs(c - f) for c, f in zip(colours, floats)]
result = {
    "file": path,
    "vertices": n,
    "blender": bpy.app.version_string,
    "colour_domain": attr.domain,
    "max_abs": max(diffs),
    "mean_abs": sum(diffs) / n,
}
print(json.dumps(result))
sys.exit(0 if result["max_abs"] <= 0.02 else 1)
