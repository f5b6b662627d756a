#!/usr/bin/env bash
# Cross-check for the embedded target (Jetson-class aarch64):
#   1. unit + integration tests of shm_types, rcmot-radar and rcmot-radar-fft built for
#      aarch64-unknown-linux-gnu and run under qemu-aarch64 (user mode);
#   2. `cargo build --workspace` for aarch64 (every crate, binaries included).
# Separate target dir (target/aarch64) so host builds are not invalidated.
# Usage: .ci/cross-aarch64.sh            (installs what it needs with apt-get / rustup)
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
echo "== cargo test (aarch64 under qemu): shm_types rcmot-radar rcmot-radar-fft"
cargo test --target "$TARGET" --target-dir "$TARGET_DIR" \
    -p shm_types -p rcmot-radar -p rcmot-radar-fft
t1=$(date +%s)
echo "== cargo build --workspace (aarch64)"
cargo build --target "$TARGET" --target-dir "$TARGET_DIR" --workspace --all-targets
t2=$(date +%s)
echo "== aarch64 OK: tests $((t1 - t0)) s, workspace build $((t2 - t1)) s"
