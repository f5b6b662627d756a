#!/usr/bin/env bash
# The rcmot test command (README): sets up what the tests need, builds every binary the
# integration tests start as real processes, and runs the whole test suite.
# Release profile: the simulator, FFT and pipeline tests process real 32 MiB frames.
# rcmot-camera-ingest is built and tested with its `gstreamer` feature (real pipelines): the
# GStreamer dev packages must be installed (.ci/run installs them; the check below names them).
set -euo pipefail
cd "$(dirname "$0")/.."

# Every cargo call of the test command resolves features the same way (.ci/run's clippy and
# scenario steps pass the same flag): a build without it compiles most of the workspace again.
# `rcmot-workspace/zenoh` builds rcmot-bridge and rcmot-fleet with Zenoh (TCP + TLS transports,
# user/password auth) and enables their loopback tests (tests/fleet_bridge.rs, fleet_site.rs).
features=(--features rcmot-camera-ingest/gstreamer,rcmot-workspace/zenoh)
gst_pkgs=(pkg-config libgstreamer1.0-dev libgstreamer-plugins-base1.0-dev
  gstreamer1.0-plugins-base gstreamer1.0-plugins-good)
if ! pkg-config --exists gstreamer-1.0 gstreamer-app-1.0 gstreamer-video-1.0 2>/dev/null &&
  command -v apt-get >/dev/null; then
  # A fresh machine: install them (root, or sudo without a password), as .ci/run does.
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo -n"
  echo "== installing ${gst_pkgs[*]} (GStreamer for camera_ingest's gstreamer feature)" >&2
  { $SUDO apt-get update -qq &&
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends \
      "${gst_pkgs[@]}"; } >&2 || true
fi
if ! pkg-config --exists gstreamer-1.0 gstreamer-app-1.0 gstreamer-video-1.0 2>/dev/null; then
  echo "error: the test command builds rcmot-camera-ingest with --features gstreamer, which needs" >&2
  echo "  GStreamer's development files and pkg-config (Debian/Ubuntu, as root or with sudo):" >&2
  echo "  apt-get install pkg-config libgstreamer1.0-dev libgstreamer-plugins-base1.0-dev \\" >&2
  echo "    gstreamer1.0-plugins-base gstreamer1.0-plugins-good" >&2
  exit 1
fi

# The Python venv (mostly downloads) is set up while cargo compiles.
pylog=$(mktemp)
trap 'rm -f "$pylog"' EXIT
./tools/setup-python.sh >"$pylog" 2>&1 &
py_pid=$!

# One build of the binaries and every test target. `--tests` makes cargo resolve features as
# `cargo test` does (dev-dependencies active): with `--bins` alone seven dependencies (libc,
# ndarray, memchr, regex, zerocopy, ...) got other features, so `cargo test` compiled them and
# every crate above them (iceoryx2, the whole workspace) a second time.
if ! cargo build --release --workspace --bins --tests "${features[@]}"; then
  wait "$py_pid" || true
  exit 1
fi
if ! wait "$py_pid"; then
  cat "$pylog" >&2
  echo "error: tools/setup-python.sh failed" >&2
  exit 1
fi
export ORT_DYLIB_PATH=${ORT_DYLIB_PATH:-$(ls "$PWD"/.venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.1.* | head -n 1)}
cargo test --release --workspace "${features[@]}" "$@"
# Nothing of ours may be left in /dev/shm.
left=$(ls /dev/shm 2>/dev/null | grep -E 'rcmot|iox2' || true)
if [ -n "$left" ]; then
  echo "error: shared-memory files left behind in /dev/shm:" >&2
  echo "$left" >&2
  exit 1
fi
