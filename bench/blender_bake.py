#!/usr/bin/env python3
"""Blender's Cycles AO texture bake of an OBJ, for scale in BENCHMARKS.md (PyPI `bpy`).

  python3 bench/blender_bake.py MESH.obj SIZE SAMPLES OUT.png [THREADS]

Bakes type 'AO' into a SIZE x SIZE float image on the CPU, margin 16 (Blender's default),
AO distance 100 scene units (effectively unbounded for the shipped meshes); prints JSON with the
bake's seconds (the `bpy.ops.object.bake` call alone).
"""
import json
import sys
import time

import bpy

path, size, samples, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
threads = int(sys.argv[5]) if len(sys.argv) > 5 else 2
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.obj_import(filepath=path)
obj = bpy.context.selected_objects[0]
scene = bpy.context.scene
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.samples = samples
scene.render.threads_mode = "FIXED"
scene.render.threads = threads
if scene.world is None:
    scene.world = bpy.data.worlds.new("world")
scene.world.light_settings.distance = 100.0
scene.render.bake.margin = 16
img = bpy.data.images.new("ao", size, size, float_buffer=True)
mat = bpy.data.materials.new("bake")
mat.use_nodes = True
node = mat.node_tree.nodes.new("ShaderNodeTexImage")
node.image = img
mat.node_tree.nodes.active = node
obj.data.materials.clear()
obj.data.materials.append(mat)
bpy.context.view_layer.objects.active = obj
obj.select_set(True)
t0 = time.perf_counter()
bpy.ops.object.bake(type="AO")
secs = time.perf_counter() - t0
img.filepath_raw = out
img.file_format = "PNG"
img.save()
print(json.dumps({"blender": bpy.app.version_string, "size": size, "samples": samples, "threads": threads, "seconds": secs}))
