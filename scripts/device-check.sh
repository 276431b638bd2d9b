#!/usr/bin/env bash
# The GPU check for a machine with a real GPU and no Rust toolchain: the GPU tests, `bench`
# (every size, with normals) and `bench --latency`, one JSON line per figure, in well under
# 8 minutes.
#
#   scripts/device-check.sh --prepare   # here: release builds into .device/ (git-ignored)
#   scripts/device-check.sh             # there, from the repository root, carrying .device
#
# The test binary was compiled with this checkout's absolute path (assets and the command are
# found through it), so the check links that path to wherever the tree landed.
set -euo pipefail
cd "$(dirname "$0")/.."

if [[ "${1:-}" == "--prepare" ]]; then
    cargo build --release --locked
    tests=$(cargo test --release --locked --test gpu --no-run --message-format=json 2>/dev/null |
        python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "gpu" and m.get("executable"):
        print(m["executable"])')
    rm -rf .device && mkdir -p .device
    cp target/release/markerskin .device/markerskin
    cp "$tests" .device/gpu-tests
    pwd >.device/built-at
    grep -qx '/.device/' .git/info/exclude 2>/dev/null || echo '/.device/' >>.git/info/exclude
    ls -l .device
    exit 0
fi

built_at=$(cat .device/built-at)
if [[ "$built_at" != "$PWD" && ! -e "$built_at" ]]; then
    mkdir -p "$(dirname "$built_at")"
    ln -s "$PWD" "$built_at"
fi
mkdir -p "$built_at/target/release"
cp -f .device/markerskin "$built_at/target/release/markerskin" 2>/dev/null || true
export MARKERSKIN_REQUIRE_GPU=1 XDG_RUNTIME_DIR=/tmp
bin=.device/markerskin
status=0

"$bin" inspect --gpu --json | python3 -c 'import json,sys; print(json.dumps({"adapters": json.load(sys.stdin)}))' ||
    "$bin" inspect --gpu
# Each GPU test as a line: name and whether it passed.
# (The window tests need Xvfb, which the GPU machines lack: they run in CI on lavapipe.)
.device/gpu-tests --test-threads 1 --skip view:: 2>&1 | python3 -c 'import json,re,sys
failed = 0
for l in sys.stdin:
    m = re.match(r"test (\S+) \.\.\. (ok|FAILED|ignored)", l)
    if m:
        failed += m[2] == "FAILED"
        print(json.dumps({"test": m[1], "result": m[2]}), flush=True)
sys.exit(1 if failed else 0)' || status=1
# Throughput at every size (GPU with and without normals), then latency, GPU and CPU.
sizes=${DEVICE_CHECK_SIZES:-10000,100000,1000000}
"$bin" bench --gpu --json --vertices "$sizes"
"$bin" bench --latency --json --vertices "$sizes" --frames 200
exit $status
