#!/usr/bin/env bash
# Cross-check for the embedded target (Jetson-class aarch64):
#   1. unit + integration tests of shm_types, rcmot-radar and rcmot-radar-fft built for
#      aarch64-unknown-linux-gnu and run under qemu-aarch64 (user mode): the NEON and portable
#      FFT kernels really run and match the reference on aarch64;
#   2. `cargo check --workspace --all-targets` for aarch64: every crate, binary, test, bench and
#      example type-checks with its cfg(target_arch = "aarch64") paths (no code generation:
#      the codegen of the three crates above is exercised by step 1).
#   Default features only: rcmot-camera-ingest's `gstreamer` feature links the system GStreamer,
#   which would need the arm64 GStreamer dev packages (multiarch) here; it is built and tested
#   on the host (tools/test.sh) and builds natively on a Jetson (docs/camera.md).
# Release profile: measured on this 2-core machine (loaded), the release test build of the three
# crates took 298 s and their qemu run 9 s, against 592 s and 28 s in the dev profile (deps at
# opt-level 2 and unoptimised FFT code under qemu); the check took 147 s where the dev build of
# every target took 612 s. Own target dir (target/aarch64), so that it can run beside a host build
# (.ci/run starts it in the background at nice 19) without waiting on that build's lock.
# Usage: .ci/cross-aarch64.sh    installs what it needs (apt-get, rustup), then tests and checks
set -euo pipefail
cd "$(dirname "$0")/.."

TARGET=aarch64-unknown-linux-gnu
TARGET_DIR=${CROSS_TARGET_DIR:-target/aarch64}

need=()
command -v aarch64-linux-gnu-gcc >/dev/null || need+=(gcc-aarch64-linux-gnu)
[ -d /usr/aarch64-linux-gnu/lib ] || need+=(libc6-dev-arm64-cross)
command -v qemu-aarch64 >/dev/null || need+=(qemu-user)
if [ ${#need[@]} -gt 0 ]; then
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO=sudo
    echo "== installing ${need[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need[@]}"
fi
rustup target list --installed | grep -qx "$TARGET" || rustup target add "$TARGET"

export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64 -L /usr/aarch64-linux-gnu"
export CC_aarch64_unknown_linux_gnu=aarch64-linux-gnu-gcc
export AR_aarch64_unknown_linux_gnu=aarch64-linux-gnu-ar

t0=$(date +%s)
echo "== cargo test --release (aarch64 under qemu): shm_types rcmot-radar rcmot-radar-fft"
cargo test --release --target "$TARGET" --target-dir "$TARGET_DIR" \
    -p shm_types -p rcmot-radar -p rcmot-radar-fft
t1=$(date +%s)
echo "== cargo check --workspace --all-targets (aarch64)"
cargo check --release --target "$TARGET" --target-dir "$TARGET_DIR" --workspace --all-targets
t2=$(date +%s)
echo "== aarch64 OK: qemu tests $((t1 - t0)) s, workspace check $((t2 - t1)) s"
