# Blender imports a skinned glTF of markerskin's and evaluates it at every keyframe; its vertex
# positions must match ours (the .npy of the file's own skinning) within TOLERANCE of the face.
#   blender -b --factory-startup --python scripts/blender_check.py -- FILE.glb SKIN.npy
import sys

import numpy

# Debian's Blender 3.4 importer calls numpy.bool, which numpy 1.24 removed.
numpy.bool = numpy.bool_
import bpy  # noqa: E402

TOLERANCE = 1e-4
glb, npy = sys.argv[sys.argv.index("--") + 1 :][:2]
ours = numpy.load(npy)  # [frames, vertices, 3], glTF axes
frames, vertices = ours.shape[0], ours.shape[1]
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps, scene.render.fps_base = 30, 1.0
bpy.ops.import_scene.gltf(filepath=glb)
meshes = [o for o in scene.objects if o.type == "MESH"]
assert len(meshes) == 1, [o.name for o in scene.objects]
obj = meshes[0]
face = numpy.linalg.norm(ours[0].max(axis=0) - ours[0].min(axis=0))
worst = 0.0
# The importer puts the keyframes on the scene's frames at its fps; the action's range says where.
action_range = None
for arm in [o for o in scene.objects if o.type == "ARMATURE"]:
    if arm.animation_data and arm.animation_data.action:
        action_range = tuple(arm.animation_data.action.frame_range)
print(f"blender {bpy.app.version_string}: {vertices} vertices, {frames} keyframes, action frames {action_range}")
start = action_range[0] if action_range else 0.0
step = (action_range[1] - action_range[0]) / max(frames - 1, 1) if action_range else 1.0
for f in range(frames):
    at = start + f * step
    scene.frame_set(int(at), subframe=at - int(at))
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    m = obj.matrix_world
    if len(mesh.vertices) != vertices:
        print(f"FAIL: Blender has {len(mesh.vertices)} vertices, the file {vertices}")
        sys.exit(1)
    world = numpy.array([tuple(m @ v.co) for v in mesh.vertices])
    # Blender is Z-up: glTF (x, y, z) = Blender (x, z, -y).
    gltf = numpy.stack([world[:, 0], world[:, 2], -world[:, 1]], axis=1)
    err = numpy.linalg.norm(gltf - ours[f], axis=1).max() / face
    worst = max(worst, err)
    evaluated.to_mesh_clear()
print(f"Blender against markerskin: worst {worst:.2e} of the face's size over {frames} keyframes")
sys.exit(0 if worst < TOLERANCE else 1)
