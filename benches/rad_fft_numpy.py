#!/usr/bin/env python3
"""NumPy reference of DESIGN.md's RAD definition (same math as rcmot_radar_fft), timed.

Default profile: 256 samples, 64 loops, TX order [0, 2, 1], 4 RX; azimuth array = TX0·RX0..3
(slot 0) then TX2·RX0..3 (slot 1), zero-padded to 256. Prints `numpy_median_ms <x>`.

    .venv/bin/python benches/rad_fft_numpy.py [--frames 10] [--check adc.bin rad.npy]
"""
import argparse
import time

import numpy as np

N, L, T, RX, A = 256, 64, 3, 4, 256
SLOTS = [0, 1]  # chirp slots of TX0 and TX2


def rad(adc):
    """adc: complex (chirps=L*T, RX, N) -> RAD (N, A, L) complex64."""
    frame = adc.reshape(L, T, RX, N)
    x = np.concatenate([frame[:, s] for s in SLOTS], axis=1)  # (L, 8, N)
    x = x * np.hanning(N)
    x1 = np.fft.fft(x, axis=2)  # range, no shift
    x1 = x1 * np.hanning(L)[:, None, None]
    x2 = np.fft.fftshift(np.fft.fft(x1, axis=0), axes=0)  # Doppler (L, 8, N)
    x3 = np.fft.fftshift(np.fft.fft(x2, n=A, axis=1), axes=1)  # azimuth (L, A, N)
    return np.ascontiguousarray(x3.transpose(2, 1, 0)).astype(np.complex64)


def decode_bin(raw):
    """DCA1000 2-lane: int16 groups [I0 I1 Q0 Q1]."""
    g = raw.reshape(-1, 4).astype(np.float32)
    out = np.empty(g.shape[0] * 2, np.complex64)
    out[0::2] = g[:, 0] + 1j * g[:, 2]
    out[1::2] = g[:, 1] + 1j * g[:, 3]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--check", nargs=2, metavar=("ADC_BIN", "RAD_NPY"),
                    help="compare frame 0 of a capture with an rcmot fft .npy")
    a = ap.parse_args()
    if a.check:
        raw = np.fromfile(a.check[0], dtype="<i2", count=L * T * RX * N * 2)
        ref = rad(decode_bin(raw).reshape(L * T, RX, N))
        got = np.load(a.check[1])
        err = np.abs(got - ref).max() / np.abs(ref).max()
        print(f"max relative error {err:.3e}")
        raise SystemExit(0 if err < 1e-5 else 1)
    rng = np.random.default_rng(1)
    adc = (rng.integers(-2048, 2048, (L * T, RX, N))
           + 1j * rng.integers(-2048, 2048, (L * T, RX, N))).astype(np.complex64)
    rad(adc)
    times = []
    for _ in range(a.frames):
        t0 = time.perf_counter()
        rad(adc)
        times.append((time.perf_counter() - t0) * 1e3)
    times.sort()
    print(f"numpy rad: p50 {np.median(times):.1f} ms, min {times[0]:.1f} ms ({a.frames} frames, numpy {np.__version__})")
    print(f"numpy_median_ms {np.median(times):.3f}")


if __name__ == "__main__":
    main()
