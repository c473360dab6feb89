"""Bench: time-delay-embedded wavelet MRA on one Table 5 window.

Window: 30 Hz, high load (seed 000, Table 5): fs = 66,666.67 Hz, length m = 48,333 samples,
delay d = 33,333 (15 revolutions), 8 levels, db8, symmetric mode. Signal: a synthetic
gear vibration (32-tooth mesh at 960 Hz with two harmonics, shaft-order sidebands, a
once-per-revolution impulse exciting a 5 kHz resonance, and noise).

Prints: plan time (once per window size), per-window time with the plan reused, the plain
pywt.wavedec/waverec MRA on the same window as the peer and the ratio, an estimate of the
explicit reference path (decompose all d rows of H and Hankel-average) from a batch of rows,
and how far the stationary-wavelet MRA (pywt.mra, transform="swt") is from the embedded MRA.
Target: < 0.5 s per window.

Run: python bench/features_wavelet.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
import pywt

from gearcm.features.hankel import delay_embedding
from gearcm.features.levels import level_features
from gearcm.features.wavelet import (
    WaveletParams,
    _mra_rows,
    embedded_wavelet_components,
    plan_embedded_wavelet,
    wavelet_components,
)

ROOT = Path(__file__).resolve().parents[1]

FS = 66_666.67
F_SHAFT = 30.0003  # effective speed of the Table 5 row (15 fs / d)
TEETH = 32
M, D = 48_333, 33_333


def gear_signal(seed: int = 0) -> np.ndarray:
    t = np.arange(M) / FS
    theta = 2 * np.pi * F_SHAFT * t
    rng = np.random.default_rng(seed)
    x = np.zeros(M)
    for h, a in ((1, 1.0), (2, 0.45), (3, 0.2)):
        x += a * (1 + 0.2 * np.cos(theta + 0.3 * h)) * np.sin(h * TEETH * theta + 0.7 * h)
    x += 0.3 * np.sin(theta) + 0.1 * np.sin(2 * theta + 1.0)
    # once per revolution: impulse response of a 5 kHz resonance (damping ratio 3 %)
    phase = np.mod(theta / (2 * np.pi), 1.0)
    since = phase / F_SHAFT  # s since the impulse at angle 0
    wn = 2 * np.pi * 5000.0
    x += 0.8 * np.exp(-0.03 * wn * since) * np.sin(wn * since)
    return x + 0.15 * rng.standard_normal(M)


def best_of(fn, repeats: int) -> tuple[float, float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), float(np.median(times)), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    params = WaveletParams("db8", "symmetric", 8)
    x = gear_signal()
    print(f"window m={M}, delay d={D}, row length n={M - D + 1}, {params}")
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, cores={os.cpu_count()}")

    t_plan, _, plan = best_of(lambda: plan_embedded_wavelet(M, D, params), 2)
    print(
        f"plan (once per window size): {t_plan:.3f} s, {plan.nbytes / 1e6:.1f} MB, "
        f"boundary coefficients per level {plan.n_boundary}, interior {plan.n_interior}"
    )
    best, med, emb = best_of(lambda: embedded_wavelet_components(x, D, params, plan=plan), args.repeats)
    print(f"embedded MRA, plan reused:  best {best:.4f} s  median {med:.4f} s per window")
    t_cold, _, _ = best_of(lambda: embedded_wavelet_components(x, D, params), 1)
    print(f"embedded MRA, plan built:   {t_cold:.3f} s per window")
    pbest, pmed, plain = best_of(lambda: wavelet_components(x, params), args.repeats)
    print(f"peer: plain pywt.wavedec/waverec MRA: best {pbest:.4f} s  median {pmed:.4f} s")
    print(f"ratio embedded / plain (plan reused): {med / pmed:.1f} x")
    print(
        f"sum of components - window: embedded {np.max(np.abs(emb.sum(0) - x)):.2e}, plain {np.max(np.abs(plain.sum(0) - x)):.2e}"
    )

    rows = 64
    H = np.array(delay_embedding(x, D)[:rows])
    t_rows, _, _ = best_of(lambda: _mra_rows(H, params), 2)
    print(
        f"explicit reference path (decompose all {D} rows of H): about {t_rows * D / rows:.0f} s "
        f"(from {rows} rows in {t_rows:.3f} s; Hankel averaging not included)"
    )

    L = 48_128  # a multiple of 2^8, as the SWT needs
    swt = np.array(pywt.mra(x[:L], "db8", level=8, transform="swt"))  # [approx, D8..D1]
    swt = np.concatenate([swt[1:][::-1], swt[:1]])
    core = slice(4_000, L - 4_000)
    rel = np.linalg.norm(swt[:, core] - emb[:, core], axis=1) / np.linalg.norm(emb[:, core], axis=1)
    print("relative L2 distance SWT MRA vs embedded MRA (interior), levels 1..8, approx:")
    print("  " + " ".join(f"{r:.3f}" for r in rel))
    rel_plain = np.linalg.norm(plain[:, core] - emb[:, core], axis=1) / np.linalg.norm(emb[:, core], axis=1)
    print("relative L2 distance plain DWT MRA vs embedded MRA (interior):")
    print("  " + " ".join(f"{r:.3f}" for r in rel_plain))

    fbest, fmed, feats = best_of(
        lambda: level_features(emb, FS, F_SHAFT, TEETH, method="wavelet", delay=D, last_label="approx"), 2
    )
    print(f"level_features on the 9 components: best {fbest:.3f} s  median {fmed:.3f} s ({len(feats)} features)")


if __name__ == "__main__":
    main()
