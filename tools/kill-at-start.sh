#!/usr/bin/env bash
# Crash-at-start-up stress of the dead-node clean-up (docs/ipc.md, crates/ipc/src/stale.rs):
# N times, SIGKILLs rcmot-calibrate 5-64 ms after its start (mostly while it opens its ports),
# then starts a second one, which must clean the dead node, and stops it with SIGINT. Counts
# the runs that leave files of the namespace behind (besides iceoryx2's node-counter segment),
# prints them and removes them, and the runs whose second process ignored SIGINT.
#
#   cargo build --release -p rcmot-calibrate && tools/kill-at-start.sh 80
#   BIN=/path/to/another/rcmot-calibrate tools/kill-at-start.sh 40   # e.g. an older build
set -u
cd "$(dirname "$0")/.."
BIN=${BIN:-target/release/rcmot-calibrate}
N=${1:-40}
[ -x "$BIN" ] || { echo "error: $BIN is not built (cargo build --release -p rcmot-calibrate)" >&2; exit 2; }
ns=killstart$$
root=${RCMOT_IPC_ROOT:-/tmp/rcmot-$(id -u)}
work=$(mktemp -d)
p=""
finish() {
  [ -n "$p" ] && kill -9 "$p" 2>/dev/null
  rm -rf "$work" /dev/shm/rcmot_"${ns}"_*
  find "$root" -name "rcmot_${ns}_*" -exec rm -rf {} + 2>/dev/null
}
# Whatever stops the script, nothing of its namespace stays behind.
trap finish EXIT
trap 'exit 130' INT TERM
state=$work/calibration.json
left_files() {
  { ls /dev/shm; find "$root" -name "rcmot_${ns}_*" -printf '%p\n'; } 2>/dev/null |
    grep "rcmot_${ns}_" | grep -v global_mgmt
}
bad=0
lost=0
for i in $(seq 1 "$N"); do
  RUST_LOG=warn "$BIN" --namespace "$ns" --state-file "$state" >/dev/null 2>&1 &
  p=$!
  sleep "0.0$((RANDOM % 60 + 5))"
  kill -9 "$p"
  wait "$p" 2>/dev/null
  RUST_LOG=warn "$BIN" --namespace "$ns" --state-file "$state" >/dev/null 2>"$work/err.log" &
  p=$!
  sleep 0.4
  kill -INT "$p"
  # A clean stop takes milliseconds; one still running after 5 s lost the SIGINT.
  for _ in $(seq 1 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
  if kill -0 "$p" 2>/dev/null; then
    lost=$((lost + 1))
    echo "run $i: the second process ignored SIGINT for 5 s (killed)"
    kill -9 "$p"
  fi
  wait "$p" 2>/dev/null
  rc=$?
  left=$(left_files)
  if [ -n "$left" ]; then
    bad=$((bad + 1))
    echo "run $i: $(echo "$left" | wc -l) file(s) left (the second process exited with $rc):"
    echo "$left" | while read -r f; do stat -c '  %A %s %n' "$f" "/dev/shm/$f" 2>/dev/null; done
    grep -v "^\s*$" "$work/err.log" | grep -iv "^ *[0-9]*:\|^ *at " | tail -4 | cut -c1-400 | sed 's/^/  | /'
    echo "$left" | while read -r f; do rm -rf "$f" "/dev/shm/$f"; done
  fi
done
echo "runs leaving files behind: $bad of $N; SIGINTs lost: $lost"
[ "$bad" -eq 0 ] && [ "$lost" -eq 0 ]
