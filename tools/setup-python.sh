#!/usr/bin/env bash
# Creates .venv with the Python packages rcmot's tests, fixtures and reference benchmarks use:
# numpy (FFT reference), onnx (fixture models), onnxruntime (the ONNX Runtime shared library that
# rcmot loads with ort's load-dynamic), motmetrics (CLEAR MOT cross-check), trackeval (HOTA / IDF1
# cross-check; installed without its plotting and COCO dependencies, which the metrics and the
# MOTChallenge loader never import — it needs only numpy and scipy, and works with NumPy 2).
# mcap (independent read-back of recordings, tools/rcmot/tests/record_mcap.rs). Idempotent.
# `--runtime-only` installs onnxruntime alone (what `./run-demo` needs for the camera detector).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
if [ "${1:-}" = "--runtime-only" ]; then
  .venv/bin/python -m pip install -q --disable-pip-version-check "onnxruntime==1.31.1"
  lib=$(ls .venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.1.* | head -n 1)
  echo "ONNX Runtime library: $lib"
  exit 0
fi
.venv/bin/python -m pip install -q --disable-pip-version-check \
  "numpy>=2.0,<2.5" "onnx==1.23.2" "onnxruntime==1.31.1" "motmetrics==1.4.0" "scipy>=1.10,<2" "mcap==1.2.2"
.venv/bin/python -m pip install -q --disable-pip-version-check --no-deps "trackeval==1.3.0"
lib=$(ls .venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.1.* | head -n 1)
echo "ONNX Runtime library: $lib"
