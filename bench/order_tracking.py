"""Tacholess order tracking against a known angle (issue 15, item 2): a benchmark, it asserts nothing.

    python bench/order_tracking.py             # the tables and docs/figures/order-tracking-*.png (~1 min)
    python bench/order_tracking.py --no-figures

For speed fluctuations of 1, 5 and 10 % it runs :func:`gearcm.features.order_tracking.track_shaft_angle`
on signals whose shaft angle theta(t) is known, and measures against the truth:

- angle error: rms over the record of theta_est - theta minus its mean (a constant angle
  offset is unobservable without a tachometer), rad;
- speed error: rms of f_est - f over the nominal speed, %;
- TSA: the 12 gear condition indicators (gcm.*, :func:`gearcm.features.indicators.gear_condition_indicators`)
  of the TSA by the estimated angle against those of the TSA by the true angle, as
  |est - true| / |true| (median and largest over the 12), and the TSA waveform's relative
  rms difference after the best circular alignment (a constant angle offset rotates the TSA);
- the same for the peer, the nominal constant speed theta = 2 pi f_0 t (no tracking), so the
  ratio peer / tracked is what tracking buys;
- runtime: the tracking (warm, best of 3) over the TSA of the same record.

Signals:

1. ``fm``: a closed-form angle theta = 2 pi f_0 t + (d f_0 / f_m) sin(2 pi f_m t) (speed
   f_0 (1 + d cos 2 pi f_m t)), f_0 = 30 Hz, 32 teeth, 25.6 kHz, 10 s, f_m = 0.5 Hz: the gear
   signal of bench/features_mrdmd.py written in the angle (three mesh harmonics with amplitude
   and phase modulation at shaft orders 1 and 2, shaft orders 1 and 2, a once-per-revolution
   3.2 kHz resonance burst: the local fault) plus white noise of 0.3 (the mesh amplitude is 1);
2. ``fm-fast``: the same at f_m = 2 Hz (the NREL 5-MW drivetrain mode is 2.2 Hz);
3. ``gear-pair``: the simulator's gear pair of configs/benchmark.toml (16 teeth, 202 Hz, 8 %
   crack, ideal gears) driven at the prescribed speed ratio 1 + d cos(2 pi f_m t),
   f_m = f_0 / 60 (:meth:`gearcm.simulate.ShaftMotion.from_speed_ratio`), 300 revolutions:
   the mesh acceleration with 20 dB sensor noise; the true angle is the simulator's shaft
   angle channel;
4. ``gear+path``: the same seen through that config's transmission path (housing modes at
   2.9 and 7.1 kHz, which the mesh harmonics sweep across), with its second-stage mesh and
   bearing noise.

For 3 and 4 the tracked error is set against its quasi-static prediction: the phase of the
tracked order in noise-free runs at constant speed ratios 0.88..1.12 (the pair's dynamics and
the path), read at the instantaneous speed and divided by the order.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gearcm.features.indicators import gear_condition_indicators
from gearcm.features.order_tracking import OrderTrackingParams, track_shaft_angle
from gearcm.features.tsa import OrderFilter, TSAParams, time_synchronous_average

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
DEVIATIONS = (0.01, 0.05, 0.10)
FM = dict(sample_rate=25_600.0, shaft_frequency=30.0, teeth=32, seconds=10.0, noise=0.3)


@dataclass
class Case:
    name: str
    deviation: float
    signal: np.ndarray
    sample_rate: float
    angle: np.ndarray  # true shaft angle, rad, 0 at sample 0
    shaft_frequency: float  # nominal, Hz
    teeth: int


def fm_angle(t: np.ndarray, deviation: float, shaft_frequency: float, modulation: float) -> np.ndarray:
    """theta(t) = 2 pi f_0 t + (d f_0 / f_m) sin(2 pi f_m t), rad."""
    return 2 * np.pi * shaft_frequency * t + deviation * shaft_frequency / modulation * np.sin(
        2 * np.pi * modulation * t
    )


def gear_signal_at(angle: np.ndarray, sample_rate: float, teeth: int, noise: float, seed: int = 0) -> np.ndarray:
    """bench/features_mrdmd.py's gear_signal with the shaft angle in place of w_s t: mesh
    harmonics and their modulation follow the angle, the 3.2 kHz burst (decay 400 /s)
    starts at every whole revolution and rings in time."""
    rng = np.random.default_rng(seed)
    t = np.arange(angle.size) / sample_rate
    am = 1 + 0.3 * np.cos(angle + 0.2) + 0.1 * np.cos(2 * angle + 0.7)
    pm = 0.2 * np.sin(angle) + 0.05 * np.sin(2 * angle + 1.0)
    s = sum(a * am * np.cos(h * (teeth * angle + pm) + h) for h, a in ((1, 1.0), (2, 0.45), (3, 0.2)))
    s = s + 0.15 * np.cos(angle + 0.4) + 0.05 * np.cos(2 * angle)
    revolutions = np.arange(np.ceil(angle[0] / (2 * np.pi)), np.floor(angle[-1] / (2 * np.pi)) + 1)
    starts = np.interp(2 * np.pi * revolutions, angle, t)
    last = np.searchsorted(starts, t, side="right") - 1
    since = t - starts[np.maximum(last, 0)]
    s = s + np.where(last >= 0, 0.6 * np.exp(-since * 400.0) * np.sin(2 * np.pi * 3200.0 * since), 0.0)
    return s + noise * rng.standard_normal(angle.size)


def fm_case(deviation: float, modulation: float, name: str) -> Case:
    fs, f0, teeth = FM["sample_rate"], FM["shaft_frequency"], FM["teeth"]
    t = np.arange(int(FM["seconds"] * fs)) / fs
    angle = fm_angle(t, deviation, f0, modulation)
    return Case(name, deviation, gear_signal_at(angle, fs, teeth, FM["noise"]), fs, angle, f0, teeth)


def _benchmark_pair():
    """configs/benchmark.toml's simulate section and its cracked (8 %) ideal gear pair."""
    from gearcm.pipelines.config import load_config
    from gearcm.pipelines.stages.simulate import plan_recordings

    config, _ = load_config(ROOT / "configs" / "benchmark.toml")
    job = next(
        j
        for j in plan_recordings(config)
        if j.health == "cracked" and j.wind == "steady" and j.quality == "ideal" and j.severity_percent == 8.0
    )
    return config.simulate, job


def simulate_pair(ratio, housing: bool, revolutions: int, snr_db: float | None, transient: int = 1):
    """The gear pair turning at ``ratio(t)`` (a function of time, s) times its nominal speed:
    (acceleration, true shaft angle, sample rate, nominal shaft Hz, teeth). ``housing``: with
    configs/benchmark.toml's transmission path and other sources, else the mesh acceleration."""
    from gearcm.pipelines.stages.simulate import SensorChain
    from gearcm.simulate import ShaftMotion, run_gear_pair, sensor_grid, sensor_record

    sim, job = _benchmark_pair()
    physical = job.physical
    f0 = physical.shaft_speed_rpm / 60.0
    grid, decimation = sensor_grid(
        physical,
        revolutions + transient,
        sample_rate=sim.sensor.sample_rate,
        max_step=sim.max_step,
        substeps=sim.substeps,
    )
    time_axis = np.linspace(0.0, 1.01 * grid.times[-1] / physical.natural_frequency + 0.01, 4000)
    motion = ShaftMotion.from_speed_ratio(
        physical.to_groups(), grid, time_axis, ratio(time_axis), physical.natural_frequency
    )
    response = run_gear_pair(physical, grid, job.crack, None, motion=motion)
    chain = SensorChain.of(sim) if housing else SensorChain()
    record = sensor_record(
        physical,
        response,
        decimation=decimation,
        transient_revolutions=transient,
        outputs=("acceleration", "shaft_angle"),
        snr_db=snr_db,
        noise_rng=np.random.default_rng(1),
        path=chain.path,
        sources=chain.sources if snr_db is not None else None,
        sources_rng=np.random.default_rng(2),
    )
    angle = record.channels["shaft_angle"]
    return record.channels["acceleration"], angle, record.sample_rate, f0, physical.teeth_driving


def gear_pair_case(deviation: float, housing: bool, revolutions: int = 300, snr_db: float = 20.0) -> Case:
    """The simulated gear pair at speed ratio 1 + d cos(2 pi (f_0 / 60) t)."""
    _, job = _benchmark_pair()
    fm = job.physical.shaft_speed_rpm / 60.0 / 60.0

    def ratio(t):
        return 1 + deviation * np.cos(2 * np.pi * fm * t)

    x, angle, fs, f0, teeth = simulate_pair(ratio, housing, revolutions, snr_db)
    return Case("gear+path" if housing else "gear-pair", deviation, x, fs, angle - angle[0], f0, teeth)


#: speed ratios of the constant-speed runs of the quasi-static prediction
RATIOS = np.linspace(0.88, 1.12, 13)


def response_phase(housing: bool, order: int) -> np.ndarray:
    """Phase (rad, unwrapped over RATIOS) of shaft order ``order`` of the simulated pair's
    noise-free vibration against order x the true angle, each at a constant speed ratio: the
    phase of the pair's dynamics (and, with ``housing``, of the transmission path) there."""
    phases = []
    for r in RATIOS:
        x, angle, *_ = simulate_pair(lambda t, r=r: np.full(t.shape, r), housing, 100, None, transient=20)
        whole = angle < angle[0] + 2 * np.pi * np.floor((angle[-1] - angle[0]) / (2 * np.pi))
        phases.append(np.angle(np.sum(x[whole] * np.exp(-1j * order * angle[whole]))))
    return np.unwrap(phases)


def quasi_static_error(case: Case, order: int, phase: np.ndarray) -> float:
    """rms of the angle error that the speed-dependent response phase alone makes: the tracked
    line's phase is order theta + phase(f(t) / f_0), so the angle is off by phase / order
    (mean removed)."""
    ratio = np.gradient(case.angle) * case.sample_rate / (2 * np.pi * case.shaft_frequency)
    error = np.interp(ratio, RATIOS, phase) / order
    return float(np.sqrt(np.mean((error - error.mean()) ** 2)))


def circular_difference(estimate: np.ndarray, truth: np.ndarray, upsample: int = 32) -> float:
    """||rotate(estimate) - truth|| / ||truth|| at the best circular rotation (to 1 / upsample
    of a sample: the cross-correlation by a zero-padded inverse FFT of the cross-spectrum)."""
    n = truth.size
    a, b = np.fft.rfft(estimate), np.fft.rfft(truth)
    correlation = np.fft.irfft(np.conj(a) * b, upsample * n)
    shift = np.argmax(correlation) / (upsample * n) * 2 * np.pi  # rad of the one-revolution TSA
    k = np.arange(a.size)
    rotated = np.fft.irfft(a * np.exp(-1j * k * shift), n)
    return float(np.linalg.norm(rotated - truth) / np.linalg.norm(truth))


def tsa_of(case: Case, angle: np.ndarray, points: int) -> np.ndarray:
    return time_synchronous_average(
        case.signal, case.sample_rate, shaft_angle=angle, params=TSAParams(points_per_revolution=points)
    ).average


def compare(case: Case, angle: np.ndarray, frequency: np.ndarray, reference: dict, points: int) -> dict:
    true_speed = np.gradient(case.angle) * case.sample_rate / (2 * np.pi)
    error = angle - case.angle
    error = error - error.mean()
    tsa = tsa_of(case, angle, points)
    indicators = gear_condition_indicators(tsa, OrderFilter(teeth=case.teeth))
    deviation = {k: abs(indicators[k] - v) / abs(v) for k, v in reference["indicators"].items()}
    return {
        "angle_rms": float(np.sqrt(np.mean(error**2))),
        "error": error,
        "speed_pct": float(100 * np.sqrt(np.mean((frequency - true_speed) ** 2)) / case.shaft_frequency),
        "tsa_diff": circular_difference(tsa, reference["tsa"]),
        "deviation": deviation,
        "median_dev": float(np.median(list(deviation.values()))),
        "max_dev": float(np.max(list(deviation.values()))),
    }


def best_of(repeats: int, call) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        times.append(time.perf_counter() - started)
    return min(times)


def measure(case: Case, params: OrderTrackingParams) -> dict:
    fs = case.sample_rate
    points = 1 << int(np.ceil(np.log2(np.max(2 * np.pi / np.diff(case.angle)))))  # samples per revolution
    truth_tsa = tsa_of(case, case.angle, points)
    reference = {"tsa": truth_tsa, "indicators": gear_condition_indicators(truth_tsa, OrderFilter(teeth=case.teeth))}
    estimate = track_shaft_angle(case.signal, fs, case.shaft_frequency, case.teeth, params)
    tracked = compare(case, estimate.shaft_angle, estimate.shaft_frequency, reference, points)
    t = np.arange(case.signal.size) / fs
    nominal = 2 * np.pi * case.shaft_frequency * t
    peer = compare(case, nominal, np.full(t.size, case.shaft_frequency), reference, points)
    track_time = best_of(3, lambda: track_shaft_angle(case.signal, fs, case.shaft_frequency, case.teeth, params))
    tsa_time = best_of(3, lambda: tsa_of(case, estimate.shaft_angle, points))
    return {
        "case": case,
        "estimate": estimate,
        "tracked": tracked,
        "peer": peer,
        "track_time": track_time,
        "tsa_time": tsa_time,
        "reference": reference["indicators"],
    }


def print_tables(rows: list[dict]) -> None:
    head = (
        f"{'signal':<10} {'d':>4} {'h':>2} {'ridge dB':>8} | {'angle rms rad':>13} {'peer':>9} {'ratio':>7} | "
        f"{'speed %':>8} {'peer':>7} | {'TSA diff':>8} {'peer':>6} | {'gcm dev med':>11} {'max':>7} "
        f"{'peer med':>8} {'max':>7} | {'track s':>7} {'TSA s':>6} {'ratio':>5}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        c, tr, pe = r["case"], r["tracked"], r["peer"]
        print(
            f"{c.name:<10} {100 * c.deviation:>3.0f}% {r['estimate'].mesh_harmonic:>2} "
            f"{r['estimate'].ridge_strength_db:>8.1f} | {tr['angle_rms']:>13.2e} {pe['angle_rms']:>9.2e} "
            f"{pe['angle_rms'] / tr['angle_rms']:>7.0f} | {tr['speed_pct']:>8.3f} {pe['speed_pct']:>7.2f} | "
            f"{tr['tsa_diff']:>8.4f} {pe['tsa_diff']:>6.2f} | {tr['median_dev']:>11.2e} {tr['max_dev']:>7.2e} "
            f"{pe['median_dev']:>8.2e} {pe['max_dev']:>7.2e} | {r['track_time']:>7.3f} {r['tsa_time']:>6.3f} "
            f"{r['track_time'] / r['tsa_time']:>5.1f}"
        )
    print(
        "\nsimulated pair: the tracked angle error against the quasi-static prediction from the response's\n"
        "phase at the tracked order, measured at constant speeds (the phase of the dynamics and path):"
    )
    for r in rows:
        if "quasi_static" in r:
            print(
                f"{r['case'].name:<10} {100 * r['case'].deviation:>3.0f}%  tracked {r['tracked']['angle_rms']:.2e} rad"
                f"  predicted {r['quasi_static']:.2e} rad"
            )
    keys = list(rows[0]["reference"])
    print("\nrelative deviation of each indicator from the true-angle TSA's, tracked / peer:")
    print(f"{'indicator':<31}" + "".join(f" {r['case'].name[:9]:>9}{100 * r['case'].deviation:>3.0f}%" for r in rows))
    for k in keys:
        cells = "".join(f" {r['tracked']['deviation'][k]:>6.0e}/{r['peer']['deviation'][k]:<6.0e}" for r in rows)
        print(f"{k:<31}{cells}")


def figures(rows: list[dict]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    FIGURES.mkdir(parents=True, exist_ok=True)
    names = list(dict.fromkeys(r["case"].name for r in rows))
    fig, axes = plt.subplots(len(names), 2, figsize=(11, 2.6 * len(names)), squeeze=False, constrained_layout=True)
    for i, name in enumerate(names):
        for r in (r for r in rows if r["case"].name == name):
            c = r["case"]
            t = np.arange(c.signal.size) / c.sample_rate
            label = f"{100 * c.deviation:.0f} %"
            axes[i, 0].plot(
                t, 1e3 * r["tracked"]["error"], lw=0.6, label=f"{label}: rms {r['tracked']['angle_rms']:.1e} rad"
            )
            axes[i, 1].plot(t, r["peer"]["error"], lw=0.8, label=f"{label}: rms {r['peer']['angle_rms']:.2g} rad")
        axes[i, 0].set_title(f"{name}: tracked angle error", fontsize=9)
        axes[i, 1].set_title(f"{name}: nominal constant speed (peer) angle error", fontsize=9)
        axes[i, 0].set_ylabel("mrad")
        axes[i, 1].set_ylabel("rad")
        for ax in axes[i]:
            ax.legend(fontsize=7, loc="upper right")
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    error_path = FIGURES / "order-tracking-error.png"
    fig.savefig(error_path, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(11, 3.6), constrained_layout=True)
    labels = [f"{r['case'].name}\n{100 * r['case'].deviation:.0f} %" for r in rows]
    x = np.arange(len(rows))
    for offset, who, color in ((-0.2, "tracked", "tab:blue"), (0.2, "peer", "tab:red")):
        med = [r[who]["median_dev"] for r in rows]
        top = [r[who]["max_dev"] for r in rows]
        ax.bar(x + offset, med, 0.38, color=color, label=f"{who}: median over the 12 indicators")
        ax.scatter(x + offset, top, color=color, marker="_", s=200, label=f"{who}: largest")
    ax.set_yscale("log")
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel("|gcm(est) - gcm(true)| / |gcm(true)|")
    ax.set_title("TSA indicators by the tracked angle and by the nominal speed, against the true-angle TSA", fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    indicators_path = FIGURES / "order-tracking-indicators.png"
    fig.savefig(indicators_path, dpi=110)
    plt.close(fig)
    return [error_path, indicators_path]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-figures", action="store_true", help="print the tables only")
    args = parser.parse_args()
    params = OrderTrackingParams()
    print(f"OrderTrackingParams() defaults: {params}\n")
    rows = []
    for dev in DEVIATIONS:
        rows.append(measure(fm_case(dev, 0.5, "fm"), params))
    for dev in DEVIATIONS:
        rows.append(measure(fm_case(dev, 2.0, "fm-fast"), params))
    for housing in (False, True):
        phases: dict[int, np.ndarray] = {}
        for dev in DEVIATIONS:
            row = measure(gear_pair_case(dev, housing), params)
            c, order = row["case"], row["estimate"].mesh_harmonic * row["case"].teeth
            if order not in phases:
                phases[order] = response_phase(housing, order)
            row["quasi_static"] = quasi_static_error(c, order, phases[order])
            rows.append(row)
    print_tables(rows)
    if not args.no_figures:
        for path in figures(rows):
            print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
