#!/usr/bin/env bash
# The rcmot test command (README): sets up what the tests need, builds every binary the
# integration tests start as real processes, and runs the whole test suite.
# Release profile: the simulator, FFT and pipeline tests process real 32 MiB frames.
set -euo pipefail
cd "$(dirname "$0")/.."
./tools/setup-python.sh >/dev/null
export ORT_DYLIB_PATH=${ORT_DYLIB_PATH:-$(ls "$PWD"/.venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.1.* | head -n 1)}
cargo build --release --workspace --bins
cargo test --release --workspace "$@"
# Nothing of ours may be left in /dev/shm.
left=$(ls /dev/shm 2>/dev/null | grep -E 'rcmot|iox2' || true)
if [ -n "$left" ]; then
  echo "error: shared-memory files left behind in /dev/shm:" >&2
  echo "$left" >&2
  exit 1
fi
