#!/usr/bin/env bash
# Stimulus batches on a real Slurm cluster (issue 24): starts a one-node cluster on this machine
# (munged, slurmctld and slurmd on localhost as root, slurm.conf.in: no cgroups), renders
# assets/experiments/cluster.toml once in one process and once as a 4-task job array on the CPU
# path with a checking job after it, requeues one task while it runs, and checks that
#   - the batch completes, the checking job exits 0 and the requeued task ran again;
#   - its manifest equals the single process's stimulus for stimulus (SHA-256), each once;
#   - nothing is left half-written, and `render --check` catches a frame corrupted by hand.
#   scripts/slurm/test-cluster.sh [MARKERSKIN_BINARY]     (as root; .ci/run installs slurm-wlm, munge)
set -euo pipefail
cd "$(dirname "$0")/../.."
export MARKERSKIN
MARKERSKIN=$(realpath "${1:-./target/debug/markerskin}")
spec=$(realpath assets/experiments/cluster.toml)
work=$(mktemp -d /tmp/markerskin-slurm.XXXXXX)
host=$(hostname -s)
limit=${SLURM_TEST_LIMIT_S:-900}
fail() { echo "FAIL: $*"; tail -n 20 "$work"/slurmctld.log "$work"/slurmd.log "$work"/cluster/*.out 2>/dev/null; exit 1; }

# munge, as its own user, with a key when the package left none.
mkdir -p /run/munge /var/lib/munge /var/log/munge /etc/munge
[ -s /etc/munge/munge.key ] || dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
chown -R munge:munge /run/munge /var/lib/munge /var/log/munge /etc/munge
chmod 0400 /etc/munge/munge.key
pgrep -x munged >/dev/null || runuser -u munge -- /usr/sbin/munged
munge -n | unmunge >/dev/null || fail "munge does not authenticate"

# The cluster.
mkdir -p "$work/state" "$work/spool"
memory=$(awk '/MemTotal/ { print int($2 / 1024 / 2) }' /proc/meminfo)
sed -e "s|@HOST@|$host|g; s|@CPUS@|$(nproc)|; s|@MEMORY@|$memory|; s|@DIR@|$work|g" \
    scripts/slurm/slurm.conf.in > "$work/slurm.conf"
export SLURM_CONF=$work/slurm.conf
stop() { scontrol shutdown >/dev/null 2>&1 || true; }
trap stop EXIT
slurmctld
slurmd
for _ in $(seq 60); do
    sinfo -h -N -o %T 2>/dev/null | grep -q idle && break
    sleep 1
done
sinfo -h -N -o %T | grep -q idle || fail "the node did not come up"
echo "cluster: $(sinfo -h -N -o '%N %c CPUs %T')"

# One process.
start=$(date +%s.%N)
"$MARKERSKIN" render --experiment "$spec" -o "$work/single" --cpu >/dev/null 2>"$work/single.log" \
    || fail "the single-process run failed: $(tail -n 3 "$work/single.log")"
single_s=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { print b - a }')

# Four tasks and the check after them; task 2 requeued while it runs.
start=$(date +%s.%N)
# The tasks inherit this environment: 100 ms a frame (a test build's knob) keeps each task
# rendering for seconds, so the poll below sees task 2 mid-stimulus; unslowed, a task of the
# debug build had come to finish in 0.75 s, between two polls.
read -r array check < <(MARKERSKIN_TEST_FRAME_DELAY_MS=100 scripts/slurm/submit.sh 4 "$spec" "$work/cluster" --cpu)
echo "submitted array $array, check $check"
requeued=no
queued=no
for _ in $(seq $((limit * 5))); do
    state=$(squeue -h -j "${array}_2" -o %T 2>/dev/null || true)
    # Seen in the queue, then gone before it was seen running: say so now, not after the
    # whole limit.
    if [ -n "$state" ]; then
        queued=yes
    elif [ "$queued" = yes ]; then
        fail "task 2 left the queue before it was seen running to requeue"
    fi
    if [ "$state" = RUNNING ] && [ -n "$(ls -A "$work/cluster/.partial" 2>/dev/null)" ]; then
        scontrol requeue "${array}_2" && requeued=yes
        # A requeued job waits two minutes before it may start again; once it does, let it
        # start now.
        for _ in $(seq 100); do
            if scontrol show job "${array}_2" | grep -q 'Reason=BeginTime'; then
                scontrol update JobId="${array}_2" StartTime=now
                break
            fi
            sleep 0.1
        done
        break
    fi
    sleep 0.2
done
[ "$requeued" = yes ] || fail "task 2 was never seen running to requeue"
for _ in $(seq "$limit"); do
    state=$(scontrol show job "$check" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | cut -d= -f2)
    case "$state" in COMPLETED | FAILED | CANCELLED | TIMEOUT) break ;; esac
    sleep 1
done
cluster_s=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { print b - a }')
[ "$state" = COMPLETED ] || fail "the checking job ended $state (limit ${limit} s): $(cat "$work"/cluster/markerskin-check-*.out)"
restarts=$(scontrol show job "${array}_2" | grep -o 'Restarts=[0-9]*' | cut -d= -f2)
[ "${restarts:-0}" -ge 1 ] || fail "task 2 was not restarted (Restarts=$restarts)"
cat "$work"/cluster/markerskin-check-*.out

# The same stimuli, byte for byte, each once; nothing half-written.
python3 - "$work/single/manifest.csv" "$work/cluster/manifest.csv" <<'PY' || fail "manifests differ"
import csv, sys
rows = [list(csv.DictReader(open(p))) for p in sys.argv[1:]]
one, many = ({r["stimulus"]: r["sha256"] for r in rs} for rs in rows)
assert len(rows[1]) == len(many), "a stimulus is listed twice"
assert one == many, {k: (one.get(k), many.get(k)) for k in set(one) | set(many) if one.get(k) != many.get(k)}
print(f"manifests: {len(one)} stimuli, SHA-256 equal to the single process's")
PY
[ -z "$(ls -A "$work/cluster/.partial" 2>/dev/null)" ] || fail "left in .partial: $(ls "$work/cluster/.partial")"

# A frame corrupted by hand is caught.
victim=$(ls "$work/cluster" | grep -v -e manifest -e '\.out$' -e '^\.' | head -n 1)
printf 'x' >> "$work/cluster/$victim/frames/frame_00002.png"
set +e
"$MARKERSKIN" render --experiment "$spec" -o "$work/cluster" --check > "$work/check.txt"
code=$?
set -e
[ "$code" -eq 1 ] && grep -q "corrupt $victim" "$work/check.txt" \
    || fail "--check exited $code on a corrupted frame: $(cat "$work/check.txt")"
echo "render --check on a corrupted frame: exit 1, $(grep corrupt "$work/check.txt" | cut -c1-80)"
printf 'slurm: 16 stimuli, 4 tasks (one requeued) %.1f s, one process %.1f s\n' "$cluster_s" "$single_s"
