# Run by Blender: blender -b --factory-startup --python bvh_to_fbx.py -- IN.bvh OUT.fbx
# Imports a BVH with Blender's importer and exports the armature and its animation as FBX (Y up,
# -Z forward, no leaf bones, baked keys), to check that FBX leaders read back (scene_reader.h).
import builtins
import sys

import bpy

src, dst = sys.argv[sys.argv.index("--") + 1:]
bpy.ops.wm.read_factory_settings(use_empty=True)
# Debian's Blender 3.4 opens BVH files with mode "rU" (see check_import.py).
import io_anim_bvh.import_bvh as import_bvh
import_bvh.open = lambda f, mode="r", *a, **k: builtins.open(f, mode.replace("U", ""), *a, **k)
bpy.ops.import_anim.bvh(filepath=src, global_scale=1.0, rotate_mode="NATIVE",
                        update_scene_fps=True, update_scene_duration=True)
bpy.ops.export_scene.fbx(filepath=dst, object_types={"ARMATURE"}, add_leaf_bones=False,
                         bake_anim=True, bake_anim_simplify_factor=0.0, axis_forward="-Z",
                         axis_up="Y", apply_unit_scale=True, global_scale=1.0)
