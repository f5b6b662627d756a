#!/usr/bin/env bash
# Benchmark of rcmot-camera-ingest's gstreamer source (docs/benchmarks.md, camera rows): for each
# size, a live videotestsrc at 30 fps for N frames through the real process into camera_frames
# (no subscriber), then the same size as fast as it goes (non-live, appsink sync=false).
# Prints frames/s, the process's CPU (user + sys over wall time) and the per-frame copy time out
# of the GstBuffer into the loaned sample (the source's summary line: mean and max).
# With gst-launch-1.0 installed (Debian gstreamer1.0-tools) it also runs the live pipeline into
# a fakesink: the CPU of the pipeline alone, so the difference is rcmot's share.
# Usage: tools/bench-gst-source.sh [frames]   (needs the binary built with --features gstreamer)
set -euo pipefail
cd "$(dirname "$0")/.."
frames=${1:-300}
bin=target/release/rcmot-camera-ingest
ns=benchgst$$
trap 'rm -f /dev/shm/rcmot_${ns}_* 2>/dev/null || true' EXIT

cpu_of() { # log command... → runs the command (stdout discarded, stderr to log); prints
  # "wall_s cpu_s" of it (bash's `time`: user + sys of the command and its children)
  local log=$1 TIMEFORMAT='%R %U %S' t
  shift
  t=$( { time "$@" >/dev/null 2>"$log"; } 2>&1)
  echo "$t" | awk '{printf "%.3f %.3f\n", $1, $2 + $3}'
}

# Wall and CPU seconds of a 1-frame run (process start, pipeline start, teardown), subtracted
# from the N-frame runs so that the CPU figures are the steady per-frame cost.
base_wall=0
base_cpu=0

report() { # label frames wall cpu [copy_mean copy_max]
  awk -v l="$1" -v n="$2" -v w="$3" -v c="$4" -v bw="$base_wall" -v bc="$base_cpu" -v m="${5:-}" -v x="${6:-}" 'BEGIN {
    sw = w - bw; sc = c - bc
    printf "%-34s %6d frames %7.1f frames/s  CPU %5.1f %% of a core, %.3f ms/frame (start-up %.2f s CPU subtracted)", l, n, (n - 1) / sw, 100 * sc / sw, 1000 * sc / (n - 1), bc
    if (m != "") printf "  copy mean %6.1f us, max %7.1f us", m, x
    printf "\n" }'
}

run() { # label pipeline max_bytes → sets run_frames run_wall run_cpu, prints unless label is -
  local log out copy
  log=$(mktemp)
  out=$(cpu_of "$log" env RUST_LOG=info "$bin" --source gstreamer --pipeline "$2" \
    --max-frame-bytes "$3" --namespace "$ns")
  copy=$(sed 's/\x1b\[[0-9;]*m//g' "$log" | grep 'gstreamer source done' |
    sed -E 's/.*published=([0-9]+).*copy_mean_us=([0-9.]+).*copy_max_us=([0-9.]+).*/\1 \2 \3/')
  rm -f "$log"
  [ -n "$copy" ] || { echo "error: $1: no summary line (did the run fail?)" >&2; exit 1; }
  set -- "$1" $copy
  run_wall=${out% *}
  run_cpu=${out#* }
  [ "$1" = - ] || report "$1" "$2" "$run_wall" "$run_cpu" "$3" "$4"
}

for size in 640x480 1280x720; do
  w=${size%x*}
  h=${size#*x}
  bytes=$((w * h * 3))
  caps="video/x-raw,width=$w,height=$h,format=RGB,framerate=30/1"
  run - "videotestsrc is-live=true num-buffers=1 ! $caps ! appsink name=sink" "$bytes"
  base_wall=$run_wall
  base_cpu=$run_cpu
  run "live 30 fps $size RGB" "videotestsrc is-live=true num-buffers=$frames ! $caps ! appsink name=sink" "$bytes"
  run "as fast as possible $size RGB" "videotestsrc num-buffers=$((frames * 4)) ! $caps ! appsink name=sink sync=false" "$bytes"
  if command -v gst-launch-1.0 >/dev/null; then
    out=$(cpu_of /dev/null gst-launch-1.0 -q videotestsrc is-live=true num-buffers=1 ! "$caps" ! fakesink)
    base_wall=${out% *}
    base_cpu=${out#* }
    out=$(cpu_of /dev/null gst-launch-1.0 -q videotestsrc is-live=true num-buffers="$frames" ! "$caps" ! fakesink)
    report "gst-launch ... ! fakesink $size" "$frames" "${out% *}" "${out#* }"
  fi
done
