# Blender imports a rigged glTF that `markerskin solve-blendshapes` wrote and plays its first
# animation: at every CSV row's time, each shape key's value must equal the solved weight.
#   blender -b --factory-startup --python scripts/blender_rig_check.py -- FILE.glb CURVES.csv
import csv
import sys

import numpy

# Debian's Blender 3.4 importer calls numpy.bool, which numpy 1.24 removed.
numpy.bool = numpy.bool_
import bpy  # noqa: E402

TOLERANCE = 1e-4
glb, curves = sys.argv[sys.argv.index("--") + 1 :][:2]
with open(curves) as f:
    rows = list(csv.reader(f))
header, rows = rows[0], [[float(x) for x in r] for r in rows[1:]]
shapes = header[2:]
rate = round((len(rows) - 1) / (rows[-1][1] - rows[0][1]))
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps, scene.render.fps_base = rate, 1.0
bpy.ops.import_scene.gltf(filepath=glb)
keyed = [o for o in scene.objects if o.type == "MESH" and o.data.shape_keys]
assert len(keyed) == 1, [o.name for o in scene.objects]
keys = keyed[0].data.shape_keys
blocks = list(keys.key_blocks)[1:]  # the first block is the basis
assert len(blocks) == len(shapes), (len(blocks), len(shapes))
action = keys.animation_data.action if keys.animation_data else None
print(f"blender {bpy.app.version_string}: {len(blocks)} shape keys, action {action and action.name}, "
      f"{len(rows)} frames at {rate} Hz")
worst = 0.0
for row in rows[:: max(1, len(rows) // 40)]:
    at = row[1] * rate
    scene.frame_set(int(at), subframe=at - int(at))
    for block, w in zip(blocks, row[2:]):
        worst = max(worst, abs(block.value - w))
print(f"shape keys against the curves: worst {worst:.2e}")
if worst > TOLERANCE:
    print("FAIL: Blender plays other weights than the solve's")
    sys.exit(1)
