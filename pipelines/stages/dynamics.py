"""The dynamics stage of the impact-meshing train (seed 001): figures and a JSON summary.

``run_dynamics`` simulates the speeds of interest (start-up time history, steady phase
portrait, Poincaré section, spectrum, largest Lyapunov exponent, regime), a speed sweep
(bifurcation diagram), a coarser sweep of spectra (waterfall) and the 7,200 r/min load study,
and writes PNG figures and ``dynamics.json`` atomically into the output directory.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from gearcm.features.dynamics import (
    amplitude_spectrum,
    bifurcation_data,
    classify_regime,
    modulation_frequencies,
    order_frequencies,
    poincare_period,
    start_up_statistics,
    waterfall,
)
from gearcm.pipelines.common import atomic_output, atomic_write_json, json_safe
from gearcm.pipelines.config import Config, load_config, parse_config
from gearcm.pipelines.errors import ConfigError
from gearcm.simulate.impact import (
    EVENT_NAMES,
    ImpactResponse,
    ImpactTrain,
    impact_grid,
    lyapunov_sweep,
    poincare_sweep,
    simulate_impact_train,
)
from gearcm.simulate.impact_core import EV_IMPACT
from gearcm.simulate.params import TimeGrid

SUMMARY = "dynamics.json"
Progress = Callable[[int, int, str], None]


def _grid(train: ImpactTrain, dyn) -> tuple[float, int]:
    return impact_grid(
        train, min_samples_per_mesh=dyn.min_samples_per_mesh, steps_per_natural_period=dyn.steps_per_natural_period
    )


def _scales(train: ImpactTrain) -> np.ndarray:
    b = max(train.half_backlash, 1e-9)
    return np.array([b, b * train.highest_natural_frequency])


def _speed_study(train: ImpactTrain, dyn) -> dict:
    """Start-up, steady window and Poincaré set at one speed (arrays kept for the figures)."""
    step, n = _grid(train, dyn)
    total = dyn.transient_mesh_periods + dyn.kept_mesh_periods
    # Whole run at one sample per mesh period: Poincaré set and the complete event log.
    strobe = simulate_impact_train(
        train,
        TimeGrid(step=step, n_samples=total * n),
        store_start=n,
        store_stride=n,
        event_capacity=max(100_000, 20 * total),
    )
    points = strobe.states[dyn.transient_mesh_periods :, 2:4]
    startup_n = min(dyn.startup_mesh_periods, total) * n
    startup = simulate_impact_train(train, TimeGrid(step=step, n_samples=startup_n), event_capacity=200_000)
    steady = simulate_impact_train(
        train, TimeGrid(step=step, n_samples=dyn.spectrum_mesh_periods * n), continue_from=strobe, event_capacity=10
    )
    hold = 0.25 * dyn.kept_mesh_periods * train.mesh_period
    stats = start_up_statistics(strobe.event_times, strobe.event_kinds, strobe.times[-1], hold)
    freqs, amps = amplitude_spectrum(steady.z, 1.0 / step)
    steady_impacts = int(
        np.sum(
            (strobe.event_kinds == EV_IMPACT) & (strobe.event_times > dyn.transient_mesh_periods * train.mesh_period)
        )
    )
    return {
        "train": train,
        "points": points,
        "startup": startup,
        "steady": steady,
        "stats": stats,
        "freqs": freqs,
        "amps": amps,
        "steady_impacts": steady_impacts,
        "penetration_max": float(np.max(startup.z) - train.half_backlash),
    }


def _regime_row(study: dict, exponent: float, dyn) -> dict:
    train = study["train"]
    per_period = exponent * train.mesh_period
    regime = classify_regime(
        study["points"],
        _scales(train),
        per_period,
        max_period=dyn.max_period,
        tolerance=dyn.period_tolerance,
        chaos_threshold=dyn.chaos_threshold,
    )
    mods = modulation_frequencies(study["freqs"], study["amps"], train.mesh_frequency)
    s = study["stats"]
    return {
        "speed_rpm": train.shaft_speed_rpm,
        "mesh_frequency_hz": train.mesh_frequency,
        "regime": regime.label,
        "period": regime.period,
        "lyapunov_per_s": exponent if math.isfinite(exponent) else None,
        "lyapunov_per_mesh_period": per_period if math.isfinite(per_period) else None,
        "impacts_before_first_mesh": s.impacts_before_first_mesh,
        "impacts_before_stable_meshing": s.impacts_before_stable,
        "time_to_stable_meshing_s": s.time_to_stable,
        "disengagements_before_stable": s.disengagements,
        "total_impacts": s.total_impacts,
        "impacts_in_kept_periods": study["steady_impacts"],
        "modulation_peaks": int(mods.size),
        "max_penetration_m": study["penetration_max"],
    }


def _pyplot():
    """matplotlib.pyplot on the file-only Agg backend (headless runs), imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _figure(path: Path, fig) -> None:
    with atomic_output(path) as fh:
        fig.savefig(fh, format="png", dpi=110)


def _plot_speed_figures(out: Path, studies: list[dict], rows: list[dict]) -> list[str]:
    plt = _pyplot()

    names = []
    k = len(studies)
    panels = {
        "time_histories.png": "start-up z(t), impacts marked",
        "phase_portraits.png": "steady phase portrait",
        "poincare_sections.png": "Poincaré section",
        "spectra.png": "spectrum of z",
    }
    figs = {name: plt.subplots(k, 1, figsize=(9, 2.2 * k), squeeze=False) for name in panels}
    for i, (study, row) in enumerate(zip(studies, rows, strict=True)):
        train = study["train"]
        b = train.half_backlash
        title = f"{train.shaft_speed_rpm:.0f} r/min: {row['regime']}"
        ax = figs["time_histories.png"][1][i, 0]
        st = study["startup"]
        ax.plot(st.times * 1e3, st.z / b, lw=0.6)
        impacts = st.events(EV_IMPACT)
        ax.plot(impacts * 1e3, np.interp(impacts, st.times, st.z) / b, "r.", ms=3, label="impacts")
        ax.axhline(1.0, color="k", lw=0.5, ls=":")
        ax.set_ylabel("z / b")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("t [ms]")
        ax = figs["phase_portraits.png"][1][i, 0]
        sd = study["steady"]
        ax.plot(sd.z / b, sd.z_velocity, lw=0.4)
        ax.set_xlabel("z / b")
        ax.set_ylabel("z' [m/s]")
        ax.set_title(title, fontsize=9)
        ax = figs["poincare_sections.png"][1][i, 0]
        pts = study["points"]
        ax.plot(pts[:, 0] / b, pts[:, 1], ".", ms=2)
        ax.set_xlabel("z / b")
        ax.set_ylabel("z' [m/s]")
        ax.set_title(title, fontsize=9)
        ax = figs["spectra.png"][1][i, 0]
        f, a = study["freqs"], study["amps"]
        top = 4.2 * train.mesh_frequency
        sel = f <= top
        ax.semilogy(f[sel], np.maximum(a[sel], 1e-16), lw=0.6)
        orders = order_frequencies(train.shaft_frequency, train.teeth_gear1, top)
        for fm in orders["mesh"]:
            ax.axvline(fm, color="r", lw=0.6, ls="--")
        for fs in orders["shaft"][:8]:
            ax.axvline(fs, color="g", lw=0.4, ls=":")
        ax.set_xlabel("frequency [Hz] (red: mesh orders, green: shaft orders)")
        ax.set_ylabel("|Z| [m]")
        ax.set_title(title, fontsize=9)
    for name, (fig, _) in figs.items():
        fig.tight_layout()
        _figure(out / name, fig)
        plt.close(fig)
        names.append(name)
    return names


def _plot_sweep_figures(out: Path, train: ImpactTrain, speeds, points, wf_speeds, wf_grid, wf) -> list[str]:
    plt = _pyplot()

    b = train.half_backlash
    x, y = bifurcation_data(speeds, points[:, :, 0] / b)
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(x, y, ",k", alpha=0.5)
    ax.set_xlabel("input speed [r/min]")
    ax.set_ylabel("z / b at the mesh period")
    ax.set_title("bifurcation diagram (Poincaré samples after the transient)")
    fig.tight_layout()
    _figure(out / "bifurcation.png", fig)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(9, 5))
    level = 20 * np.log10(np.maximum(wf, 1e-16) / max(wf.max(), 1e-300))
    mesh = ax.pcolormesh(wf_grid / 1e3, wf_speeds, level, vmin=-80, vmax=0, shading="auto")
    ax.plot(train.teeth_gear1 * wf_speeds / 60 / 1e3, wf_speeds, "w--", lw=0.6)
    ax.set_xlabel("frequency [kHz] (dashed: mesh frequency)")
    ax.set_ylabel("input speed [r/min]")
    fig.colorbar(mesh, label="dB re max")
    ax.set_title("waterfall of z")
    fig.tight_layout()
    _figure(out / "waterfall.png", fig)
    plt.close(fig)
    return ["bifurcation.png", "waterfall.png"]


def start_up_over_phases(train: ImpactTrain, dyn, mesh_periods: int, phases: int) -> tuple[dict, ImpactResponse]:
    """Start-up statistics of ``train`` from rest, averaged over ``phases`` initial mesh
    phases phi_m = 2 pi j / phases, and the response of the first phase (for plotting).

    The time to stable meshing is the mean over the phases that reach it (hold: a quarter of
    the ``mesh_periods`` record), with its standard deviation and the count of those phases.
    """
    step, n = _grid(train, dyn)
    hold = 0.25 * mesh_periods * train.mesh_period
    runs, first = [], None
    for phase in 2 * math.pi * np.arange(phases) / phases:
        t = replace(train, mesh_stiffness_phase=float(phase))
        r = simulate_impact_train(t, TimeGrid(step=step, n_samples=mesh_periods * n), event_capacity=200_000)
        s = start_up_statistics(r.event_times, r.event_kinds, r.times[-1], hold)
        first = r if first is None else first
        runs.append(
            {
                "phase_rad": float(phase),
                "max_penetration_m": float(np.max(r.z) - t.half_backlash),
                "time_to_stable_meshing_s": s.time_to_stable,
                "impacts_before_stable_meshing": s.impacts_before_stable,
                "impacts_before_first_mesh": s.impacts_before_first_mesh,
            }
        )
    stable = [x for x in runs if x["time_to_stable_meshing_s"] is not None]
    times = np.array([x["time_to_stable_meshing_s"] for x in stable])
    return {
        "max_penetration_m": float(np.mean([x["max_penetration_m"] for x in runs])),
        "time_to_stable_meshing_s": float(times.mean()) if stable else None,
        "time_to_stable_meshing_sd_s": float(times.std()) if stable else None,
        "stable_phases": len(stable),
        "impacts_before_stable_meshing": float(np.mean([x["impacts_before_stable_meshing"] for x in stable]))
        if stable
        else None,
        "impacts_before_first_mesh": float(np.mean([x["impacts_before_first_mesh"] for x in runs])),
        "phases": runs,
    }, first


def _load_study(cfg: Config, dyn, out: Path) -> tuple[dict, list[str]]:
    plt = _pyplot()

    study = dyn.load_study
    periods = min(dyn.startup_mesh_periods * 4, dyn.transient_mesh_periods + dyn.kept_mesh_periods)
    result: dict = {
        "speed_rpm": study.speed_rpm,
        "mesh_phases": study.mesh_phases,
        "drive_torque": [],
        "drive_fluctuation": [],
    }
    fig, axes = plt.subplots(2, 1, figsize=(9, 6))
    for key, values, ax in (
        ("drive_torque", study.drive_torques, axes[0]),
        ("drive_fluctuation", study.drive_fluctuations, axes[1]),
    ):
        for value in values:
            overrides = {"load_fluctuation": study.load_fluctuation}
            if key == "drive_torque":
                overrides.update(drive_torque=value, drive_fluctuation=study.load_fluctuation)
            else:
                overrides.update(drive_fluctuation=value)
            train = cfg.impact_train(shaft_speed_rpm=study.speed_rpm, **overrides)
            stats, r = start_up_over_phases(train, dyn, periods, study.mesh_phases)
            result[key].append({"value": value, **stats})
            shown = stats["phases"][0]["time_to_stable_meshing_s"]
            show = r.times <= min(r.times[-1], 4 * (shown or r.times[-1] / 4) + 2e-3)
            ax.plot(r.times[show] * 1e3, r.z[show] / train.half_backlash, lw=0.6, label=f"{key} = {value:g} N m")
        ax.axhline(1.0, color="k", lw=0.5, ls=":")
        ax.set_xlabel("t [ms]")
        ax.set_ylabel("z / b")
        ax.legend(fontsize=7)
    fig.suptitle(f"start-up at {study.speed_rpm:.0f} r/min (mesh phase 0; statistics over {study.mesh_phases} phases)")
    fig.tight_layout()
    _figure(out / "load_study.png", fig)
    plt.close(fig)
    return result, ["load_study.png"]


def run_dynamics(config: str | Path | Config | dict, out_dir: str | Path, progress: Progress | None = None) -> dict:
    """Run the dynamics study of an impact config; writes PNGs and dynamics.json into ``out_dir``.

    ``config`` is a path to a TOML file, a parsed Config or a raw mapping, with
    ``[simulate.impact]`` and ``[dynamics]``. Returns the summary written to ``dynamics.json``.
    """
    if isinstance(config, Config):
        cfg = config
    elif isinstance(config, dict):
        cfg = parse_config(config)
    else:
        cfg = load_config(config)[0]
    if cfg.simulate.model != "impact":
        raise ConfigError(
            f"simulate.model: gearcm dynamics studies the impact model; this config has "
            f"model = {cfg.simulate.model!r} (see configs/impact-paper.toml)"
        )
    dyn = cfg.dynamics
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    base = cfg.impact_train()
    n_steps = len(dyn.speeds_rpm) + 4 + (1 if dyn.load_study else 0)
    done = 0

    def tick(name: str) -> None:
        nonlocal done
        done += 1
        if progress:
            progress(done, n_steps, name)

    speeds = np.asarray(dyn.speeds_rpm, dtype=np.float64)
    exponents, renorms = lyapunov_sweep(
        base,
        speeds,
        transient_periods=dyn.transient_mesh_periods,
        periods=dyn.lyapunov_mesh_periods,
        separation=dyn.lyapunov_separation,
        min_samples_per_mesh=dyn.min_samples_per_mesh,
        steps_per_natural_period=dyn.steps_per_natural_period,
    )
    tick("lyapunov")
    studies, rows = [], []
    for rpm, lam, nr in zip(speeds, exponents, renorms, strict=True):
        study = _speed_study(base.with_speed(rpm), dyn)
        row = _regime_row(study, float(lam), dyn)
        row["lyapunov_renormalisations"] = int(nr)
        studies.append(study)
        rows.append(row)
        tick(f"{rpm:.0f} r/min")
    figures = _plot_speed_figures(out, studies, rows)

    sweep = np.linspace(dyn.sweep_min_rpm, dyn.sweep_max_rpm, dyn.sweep_count)
    points, modes, impacts = poincare_sweep(
        base,
        sweep,
        transient_periods=dyn.transient_mesh_periods,
        kept_periods=dyn.kept_mesh_periods,
        min_samples_per_mesh=dyn.min_samples_per_mesh,
        steps_per_natural_period=dyn.steps_per_natural_period,
    )
    sweep_rows = []
    scales = _scales(base)  # backlash and mesh-mode frequency: the same at every speed
    for rpm, pts, md, imp in zip(sweep, points, modes, impacts, strict=True):
        period = poincare_period(pts, scales, max_period=dyn.max_period, tolerance=dyn.period_tolerance)
        sweep_rows.append(
            {
                "speed_rpm": float(rpm),
                "period": period,
                "label": f"period-{period}" if period else "aperiodic",
                "free_fraction": float(np.mean(md == 0)),
                "impacts": int(imp),
            }
        )
    tick("sweep")

    wf_speeds = np.linspace(dyn.sweep_min_rpm, dyn.sweep_max_rpm, dyn.waterfall_count)
    f_top = 3.0 * base.teeth_gear1 * dyn.sweep_max_rpm / 60
    wf_grid = np.linspace(0.0, f_top, 1200)
    spectra_f, spectra_a, wf_rows = [], [], []
    for rpm in wf_speeds:
        t = base.with_speed(rpm)
        step, n = _grid(t, dyn)
        lead_periods = max(1, dyn.transient_mesh_periods)
        lead = simulate_impact_train(
            t, TimeGrid(step=step, n_samples=lead_periods * n), store_start=n * lead_periods, event_capacity=10
        )
        window = simulate_impact_train(
            t, TimeGrid(step=step, n_samples=dyn.spectrum_mesh_periods * n), continue_from=lead, event_capacity=10
        )
        f, a = amplitude_spectrum(window.z, 1.0 / step)
        spectra_f.append(f)
        spectra_a.append(a)
        wf_rows.append(
            {
                "speed_rpm": float(rpm),
                "modulation_peaks": int(modulation_frequencies(f, a, t.mesh_frequency).size),
                "impacts_in_window": window.n_impacts,
            }
        )
    wf = waterfall(spectra_f, spectra_a, wf_grid)
    figures += _plot_sweep_figures(out, base, sweep, points, wf_speeds, wf_grid, wf)
    tick("waterfall")

    load = None
    if dyn.load_study is not None:
        load, names = _load_study(cfg, dyn, out)
        figures += names
        tick("load study")

    summary = {
        "run": cfg.run.name,
        "model": "impact",
        "parameters": cfg.simulate.impact.model_dump(),
        "groups_at_first_speed": base.with_speed(speeds[0]).groups(),
        "natural_frequencies_hz": [float(w / (2 * math.pi)) for w in base.natural_frequencies()],
        "regimes": rows,
        "sweep": sweep_rows,
        "waterfall": wf_rows,
        "load_study": load,
        "figures": sorted(figures),
        "event_names": {str(k): v for k, v in EVENT_NAMES.items()},
        "elapsed_s": time.perf_counter() - started,
    }

    summary = json_safe(summary)
    atomic_write_json(out / SUMMARY, summary)
    tick("summary")
    return summary
