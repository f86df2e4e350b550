# Run by Blender: blender -b --factory-startup --python check_import.py -- FILE EXPECTED.json OUT.json
# Imports FILE (.bvh with Blender's BVH importer; .glb with its glTF importer), then for every
# frame reads each expected joint's world position (the pose bone's head) and writes the largest
# distance to the expected positions, in metres, with the frame and joint where it occurs.
# Blender is Z up; both importers turn a Y-up file by (x, y, z) -> (x, -z, y), undone here.
import json
import sys

import bpy

args = sys.argv[sys.argv.index("--") + 1:]
path, expected_path, out_path = args
expected = json.load(open(expected_path))
bpy.ops.wm.read_factory_settings(use_empty=True)
if path.endswith(".bvh"):
    # Debian's Blender 3.4 opens BVH files with mode "rU", which its Python 3.11 no longer
    # accepts (ValueError: invalid mode); give the importer an open() without the "U".
    import builtins
    import io_anim_bvh.import_bvh as import_bvh
    import_bvh.open = lambda f, mode="r", *a, **k: builtins.open(f, mode.replace("U", ""), *a, **k)
    bpy.ops.import_anim.bvh(filepath=path, global_scale=1.0, rotate_mode="NATIVE",
                            update_scene_fps=True, update_scene_duration=True)
else:
    # Debian's Blender 3.4 glTF importer uses numpy.bool, which bookworm's numpy 1.24 dropped.
    import numpy
    if not hasattr(numpy, "bool") or "bool" in getattr(numpy, "__former_attrs__", {}):
        numpy.bool = bool
    # glTF keys are in seconds: run the scene at the motion's rate so that frame k is key k.
    bpy.context.scene.render.fps = int(round(expected["fps"]))
    bpy.context.scene.render.fps_base = bpy.context.scene.render.fps / expected["fps"]
    bpy.ops.import_scene.gltf(filepath=path)
arms = [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]
scene = bpy.context.scene
result = {"armatures": len(arms), "frames": 0, "max_error_m": None}
if arms:
    arm = arms[0]
    # The BVH importer keys frame 1 first; the glTF importer puts time 0 on frame 0.
    first = scene.frame_start if path.endswith(".bvh") else 0
    worst = (0.0, -1, "")
    for t, row in enumerate(expected["frames"]):
        scene.frame_set(first + t)
        for j, name in enumerate(expected["joints"]):
            p = arm.matrix_world @ arm.pose.bones[name].head
            q = (p.x, p.z, -p.y)
            e = sum((q[i] - row[3 * j + i]) ** 2 for i in range(3)) ** 0.5
            if e > worst[0]:
                worst = (e, t, name)
        result["frames"] += 1
    result["max_error_m"], result["worst_frame"], result["worst_joint"] = worst
json.dump(result, open(out_path, "w"))
