"""The dynamics toolkit (features.dynamics) and the dynamics stage (pipelines.dynamics_stage)."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from gearcm.features.dynamics import (
    IMPACT,
    MESH,
    SEPARATION,
    amplitude_spectrum,
    classify_regime,
    modulation_frequencies,
    order_frequencies,
    poincare_period,
    poincare_points,
    start_up_statistics,
)
from gearcm.pipelines.config import load_config, parse_config
from gearcm.pipelines.errors import ConfigError

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "impact-paper.toml"


def test_poincare_points_take_the_end_of_each_period():
    samples = np.arange(1, 41, dtype=float)  # t_k = k, period 4
    np.testing.assert_array_equal(
        poincare_points(samples, 4, transient_periods=2), [12.0, 16.0, 20.0, 24.0, 28.0, 32.0, 36.0, 40.0]
    )


def test_period_of_a_poincare_set():
    base = np.array([[0.1, 1.0], [0.4, -2.0], [0.3, 0.5]])
    periodic = np.tile(base, (30, 1)) + 1e-9
    assert poincare_period(periodic, np.array([1.0, 10.0])) == 3
    noisy = periodic + np.random.default_rng(0).normal(0, 1e-2, periodic.shape)
    assert poincare_period(noisy, np.array([1.0, 10.0])) is None
    assert classify_regime(noisy, 1.0, 0.5).label == "chaotic"
    assert classify_regime(noisy, 1.0, 0.001).label == "quasi-periodic"
    assert classify_regime(noisy, 1.0, -0.5).label == "unresolved"
    assert classify_regime(periodic, np.array([1.0, 10.0]), -0.2).label == "period-3"


def test_amplitude_spectrum_reads_the_amplitude_of_a_bin_centred_sinusoid():
    rate, n = 1000.0, 4000
    t = np.arange(n) / rate
    freqs, amps = amplitude_spectrum(3.0 * np.sin(2 * np.pi * 50.0 * t) + 0.5, rate)
    k = int(np.argmax(amps))
    assert math.isclose(freqs[k], 50.0) and math.isclose(amps[k], 3.0, rel_tol=1e-6)


def test_modulation_frequencies_ignore_mesh_harmonics_and_find_the_rest():
    rate, n = 20000.0, 20000
    t = np.arange(n) / rate
    mesh = 300.0
    clean = np.cos(2 * np.pi * mesh * t) + 0.3 * np.cos(2 * np.pi * 2 * mesh * t)
    f, a = amplitude_spectrum(clean, rate)
    assert modulation_frequencies(f, a, mesh).size == 0
    f, a = amplitude_spectrum(clean + 0.1 * np.cos(2 * np.pi * mesh / 2 * t) + 0.05 * np.cos(2 * np.pi * 317 * t), rate)
    found = modulation_frequencies(f, a, mesh)
    assert np.any(np.isclose(found, 150.0)) and np.any(np.isclose(found, 317.0))
    orders = order_frequencies(25.0, 12, 700.0)
    np.testing.assert_allclose(orders["mesh"], [300.0, 600.0])
    assert orders["shaft"].size == 28


def test_start_up_statistics_from_an_event_log():
    times = np.array([1.0, 2.0, 3.0, 3.5, 6.0, 7.0, 7.2, 7.3])
    kinds = np.array([IMPACT, IMPACT, IMPACT, MESH, SEPARATION, IMPACT, IMPACT, MESH])
    stats = start_up_statistics(times, kinds, record_end=100.0, hold_time=10.0)
    assert stats.impacts_before_first_mesh == 3
    assert stats.time_to_stable == 7.2 and stats.impacts_before_stable == 5 and stats.disengagements == 1
    late = start_up_statistics(times, kinds, record_end=12.0, hold_time=10.0)
    assert late.time_to_stable is None


def _small_config() -> dict:
    data = tomllib.loads(CONFIG.read_text())
    data["dynamics"].update(
        speeds_rpm=[1000.0, 30000.0],
        sweep_min_rpm=20000.0,
        sweep_max_rpm=32000.0,
        sweep_count=4,
        transient_mesh_periods=200,
        kept_mesh_periods=40,
        lyapunov_mesh_periods=60,
        spectrum_mesh_periods=16,
        startup_mesh_periods=20,
        waterfall_count=2,
    )
    data["dynamics"]["load_study"].update(drive_torques=[400.0, 600.0], drive_fluctuations=[4.0])
    return data


def test_config_errors_name_the_field():
    data = _small_config()
    data["simulate"]["impact"]["backlash"] = -1.0
    with pytest.raises(ConfigError, match=r"simulate\.impact\.backlash"):
        parse_config(data, "x.toml")
    data = _small_config()
    data["dynamics"]["sweep_count"] = 1
    with pytest.raises(ConfigError, match=r"dynamics\.sweep_count"):
        parse_config(data, "x.toml")
    data = _small_config()
    data["dynamics"]["speed"] = 3
    with pytest.raises(ConfigError, match=r"dynamics\.speed: unknown field"):
        parse_config(data, "x.toml")


@pytest.mark.slow
def test_run_dynamics_writes_figures_and_a_regime_table(tmp_path):
    from gearcm.pipelines.stages.dynamics import run_dynamics

    calls = []
    summary = run_dynamics(_small_config(), tmp_path, progress=lambda d, t, n: calls.append((d, t)))
    for name in (
        "time_histories.png",
        "phase_portraits.png",
        "poincare_sections.png",
        "spectra.png",
        "bifurcation.png",
        "waterfall.png",
        "load_study.png",
    ):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    on_disk = json.loads((tmp_path / "dynamics.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    rows = {r["speed_rpm"]: r for r in on_disk["regimes"]}
    assert rows[1000.0]["regime"] == "period-1" and rows[1000.0]["lyapunov_per_mesh_period"] < 0
    assert rows[30000.0]["impacts_in_kept_periods"] > 0  # long-term impact-meshing in the resonance
    assert len(on_disk["sweep"]) == 4 and calls[-1][0] == calls[-1][1]
    # A larger drive torque presses the teeth deeper (paper, Fig. 11).
    study = on_disk["load_study"]["drive_torque"]
    assert study[1]["max_penetration_m"] > study[0]["max_penetration_m"]
    phases = on_disk["load_study"]["mesh_phases"]
    assert phases == 8 and all(len(row["phases"]) == phases for row in study)
    assert len({row["phase_rad"] for row in study[0]["phases"]}) == phases


@pytest.mark.slow
def test_shipped_load_study_drive_torque_shortens_the_start_up_more_than_its_fluctuation():
    # Paper, Figs. 11-12 at 7,200 r/min: a larger constant drive torque F1 presses the teeth
    # deeper and brings stable meshing sooner; the drive fluctuation F3 barely changes the
    # start-up. Averaged over 8 initial mesh phases (single start-ups scatter by ~1 ms).
    from gearcm.pipelines.stages.dynamics import start_up_over_phases

    config = load_config(CONFIG)[0]
    dyn = config.dynamics
    periods = dyn.startup_mesh_periods * 4

    def start_up(**loads):
        train = config.impact_train(shaft_speed_rpm=7200.0, load_fluctuation=4.0, **loads)
        return start_up_over_phases(train, dyn, periods, 8)[0]

    light, heavy = (
        start_up(drive_torque=400.0, drive_fluctuation=4.0),
        start_up(drive_torque=1000.0, drive_fluctuation=4.0),
    )
    fluctuating = start_up(drive_torque=400.0, drive_fluctuation=40.0)
    assert light["stable_phases"] == heavy["stable_phases"] == fluctuating["stable_phases"] == 8
    assert heavy["max_penetration_m"] > light["max_penetration_m"]
    assert heavy["time_to_stable_meshing_s"] < light["time_to_stable_meshing_s"]
    torque_effect = light["time_to_stable_meshing_s"] - heavy["time_to_stable_meshing_s"]
    assert abs(fluctuating["time_to_stable_meshing_s"] - light["time_to_stable_meshing_s"]) < torque_effect


def test_dynamics_command_refuses_a_gear_pair_config(tmp_path):
    from typer.testing import CliRunner

    from gearcm.pipelines.cli import app

    config = tmp_path / "pair.toml"
    config.write_text('[run]\nname = "pair"\n')
    result = CliRunner().invoke(app, ["dynamics", str(config), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "gearcm dynamics studies the impact model" in result.output
    assert "Traceback" not in result.output


def test_start_up_statistics_use_the_simulator_event_codes():
    from gearcm.features.dynamics import IMPACT, MESH, SEPARATION
    from gearcm.simulate.impact_core import EV_IMPACT, EV_MESH, EV_SEPARATION

    assert (IMPACT, MESH, SEPARATION) == (EV_IMPACT, EV_MESH, EV_SEPARATION)
