#!/usr/bin/env bash
# The rcmot test command (README): sets up what the tests need, builds every binary the
# integration tests start as real processes, and runs the whole test suite.
# Release profile: the simulator, FFT and pipeline tests process real 32 MiB frames.
set -euo pipefail
cd "$(dirname "$0")/.."

# The Python venv (mostly downloads) is set up while cargo compiles.
pylog=$(mktemp)
trap 'rm -f "$pylog"' EXIT
./tools/setup-python.sh >"$pylog" 2>&1 &
py_pid=$!

# One build of the binaries and every test target. `--tests` makes cargo resolve features as
# `cargo test` does (dev-dependencies active): with `--bins` alone seven dependencies (libc,
# ndarray, memchr, regex, zerocopy, ...) got other features, so `cargo test` compiled them and
# every crate above them (iceoryx2, the whole workspace) a second time.
if ! cargo build --release --workspace --bins --tests; then
  wait "$py_pid" || true
  exit 1
fi
if ! wait "$py_pid"; then
  cat "$pylog" >&2
  echo "error: tools/setup-python.sh failed" >&2
  exit 1
fi
export ORT_DYLIB_PATH=${ORT_DYLIB_PATH:-$(ls "$PWD"/.venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.1.* | head -n 1)}
cargo test --release --workspace "$@"
# Nothing of ours may be left in /dev/shm.
left=$(ls /dev/shm 2>/dev/null | grep -E 'rcmot|iox2' || true)
if [ -n "$left" ]; then
  echo "error: shared-memory files left behind in /dev/shm:" >&2
  echo "$left" >&2
  exit 1
fi
