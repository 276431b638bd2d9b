#!/usr/bin/env bash
# markerskin's exports in real clients (issue: exports that real clients play). Needs Debian's
# blender, python3-numpy and chromium, Node.js and pip; .ci/run installs them.
#   scripts/check_clients.sh [MARKERSKIN_BINARY]
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-./target/debug/markerskin}
out=out/clients
mkdir -p "$out"
take=assets/takes/CheeksMoCap.trc
common=(animate --mesh assets/LeePerrySmith.glb --take "$take"
    --correspondence assets/correspondences/LeePerrySmith.toml --every 30 --amplify 1.5)
# Keyframes every 30 take frames (60 Hz): 0.5 s apart.
"$bin" "${common[@]}" -o "$out/skinned8.glb" --skin-positions "$out/skinned8.npy" --max-influences 8
"$bin" "${common[@]}" -o "$out/skinned4.glb" --skin-positions "$out/skinned4.npy" --max-influences 4
"$bin" "${common[@]}" -o "$out/morph.glb" --gltf morph

# The validator and three.js from the lock file, unless installed already (.ci/run does it with
# the other packages).
[ -d scripts/gltf-check/node_modules ] || (cd scripts/gltf-check && npm ci --no-audit --no-fund --silent)
node scripts/gltf-check/validate.mjs "$out/skinned8.glb" "$out/skinned4.glb" "$out/morph.glb"
# Blender reads both influence sets (JOINTS_1/WEIGHTS_1); three.js only the first.
blender -b --factory-startup --python scripts/blender_check.py -- "$out/skinned8.glb" "$out/skinned8.npy" \
    2>&1 | grep -E "against|FAIL|Error" ; test "${PIPESTATUS[0]}" -eq 0
node scripts/gltf-check/three_check.mjs "$out/skinned4.glb" "$out/skinned4.npy" 0.5 "$out/threejs.png"

# A rigged mesh's own weights: the morph-target export above is a rig (one target per keyframe);
# solve-blendshapes writes it back with another take's curves as its first animation, which the
# validator accepts and Blender and three.js play weight for weight.
"$bin" solve-blendshapes --mesh "$out/morph.glb" --take assets/takes/NoseMoCap.trc \
    --correspondence assets/correspondences/LeePerrySmith.toml -o "$out/rig.glb" --curves "$out/rig.csv"
node scripts/gltf-check/validate.mjs "$out/rig.glb"
# The rig reshaped by `morph` keeps its targets, named, each morphed with the head.
"$bin" morph "$out/morph.glb" --age-regression long \
    --correspondence assets/correspondences/LeePerrySmith.toml -o "$out/rig_long.glb"
node scripts/gltf-check/validate.mjs "$out/rig_long.glb"
blender -b --factory-startup --python scripts/blender_rig_check.py -- "$out/rig.glb" "$out/rig.csv" \
    2>&1 | grep -E "against|FAIL|Error" ; test "${PIPESTATUS[0]}" -eq 0
node scripts/gltf-check/three_check.mjs --weights "$out/rig.glb" "$out/rig.csv"

# The cleaned take with its head track, as C3D and TRC; ezc3d reads the C3D.
"$bin" clean assets/takes/NoseMoCap.trc --markerset animface41 -o "$out/NoseMoCap_clean.c3d" --head-points
"$bin" clean assets/takes/NoseMoCap.trc --markerset animface41 -o "$out/NoseMoCap_clean.trc" --head-points
python3 scripts/c3d_check.py "$out/NoseMoCap_clean.c3d" "$out/NoseMoCap_clean.trc"
echo "clients: all checks passed"
