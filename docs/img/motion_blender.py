"""Render docs/img/motion_blender.png: an exported .glb in Blender, headless (run with the bpy wheel's python:
.venv-blender/bin/python docs/img/motion_blender.py run.glb docs/img/motion_blender.png; docs/motion.md).

The .glb of a recorded walk2d run is imported with Blender's own glTF importer; its meshes are copied at six
frames 0.8 s apart (an onion skin), then drawn with Cycles on the CPU (no display or GPU needed).
"""

import math
import sys

import bpy

FRAMES = (30, 54, 78, 102, 126, 150)


def main(glb: str, out: str) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    sc.render.fps = 30
    bpy.ops.import_scene.gltf(filepath=glb)
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    for f in FRAMES:
        sc.frame_set(f)
        bpy.context.view_layer.update()
        for o in meshes:
            c = o.copy()
            c.data = o.data
            c.animation_data_clear()
            c.parent = None
            c.matrix_world = o.matrix_world.copy()
            sc.collection.objects.link(c)
    for o in meshes:  # the animated originals stay out of the picture
        o.hide_render = True
    bpy.ops.mesh.primitive_plane_add(size=20, location=(2.0, 0, 0))
    floor = bpy.context.active_object
    mat = bpy.data.materials.new("floor")
    mat.use_nodes = True
    mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.55, 0.57, 0.6, 1)
    floor.data.materials.append(mat)
    bpy.ops.object.light_add(type="SUN", location=(0, -3, 5))
    sun = bpy.context.active_object
    sun.data.energy = 3.5
    sun.rotation_euler = (math.radians(40), 0, math.radians(-30))
    bpy.ops.object.camera_add(location=(1.6, -4.6, 1.3), rotation=(math.radians(82), 0, 0))
    sc.camera = bpy.context.active_object
    sc.camera.data.lens = 32
    sc.world = bpy.data.worlds.new("sky")
    sc.world.use_nodes = True
    sc.world.node_tree.nodes["Background"].inputs[0].default_value = (0.85, 0.88, 0.92, 1)
    sc.render.engine = "CYCLES"
    sc.cycles.device = "CPU"
    sc.cycles.samples = 16
    sc.render.resolution_x, sc.render.resolution_y = 960, 400
    sc.render.filepath = out
    bpy.ops.render.render(write_still=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
