"""The simulate stage end to end: configs, datasets, determinism, the CLI."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from gearcm.pipelines.cli import app
from gearcm.pipelines.config import load_config, parse_config
from gearcm.pipelines.errors import ConfigError
from gearcm.pipelines.formats.mcap import read_recording
from gearcm.pipelines.stages.simulate import plan_recordings, simulate_dataset
from gearcm.simulate import GearPairGroups, GearPairPhysical

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()

SMALL = """
[run]
name = "small"
seed = 7

[simulate]
revolutions = 4
transient_revolutions = 1

[simulate.wind]
duration = 60.0
time_step = 0.1

[simulate.scenarios]
severities_percent = [13.0]
wind = ["steady", "turbulent"]

[simulate.scenarios.internal_settings]
first = [0.01, 0.004, 0.002]

[simulate.sensor]
sample_rate = 50000.0
snr_db = 30.0
outputs = ["acceleration", "torque", "mesh_stiffness", "shaft_angle", "tacho"]
"""


@pytest.fixture()
def small_config(tmp_path: Path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return path


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_paper_grid_is_the_18_scenarios_healthy_and_cracked():
    config, _ = load_config(ROOT / "configs" / "paper.toml")
    jobs = plan_recordings(config)
    assert len(jobs) == 36
    assert len({j.scenario for j in jobs}) == 18
    assert {j.internal_setting for j in jobs} == {"first", "second", "third"}
    assert {j.severity_percent for j in jobs} == {10.0, 13.0, 16.0}
    assert {j.wind for j in jobs} == {"steady", "turbulent"}
    # Table 4, second setting, in metres of STE: e_j * b_c.
    second = next(j for j in jobs if j.internal_setting == "second")
    np.testing.assert_allclose(second.physical.to_groups().ste_harmonics, (0.02, 0.001, 0.009))
    # Healthy and cracked runs of a scenario share every input but the crack, seeds included.
    by_scenario: dict[str, list] = {}
    for job in jobs:
        by_scenario.setdefault(job.scenario, []).append(job)
    for pair in by_scenario.values():
        healthy, cracked = sorted(pair, key=lambda j: j.health, reverse=True)
        assert healthy.health == "healthy" and cracked.health == "cracked"
        assert healthy.crack is None and math.isclose(cracked.crack.severity * 100, cracked.severity_percent)
        assert (healthy.wind_seed, healthy.noise_seed, healthy.physical) == (
            cracked.wind_seed,
            cracked.noise_seed,
            cracked.physical,
        )


def test_paper_duration_holds_table5_windows():
    """The stated duration holds four Table 5 windows (15 revolutions + 15,000 samples) at 50 % overlap."""
    config, _ = load_config(ROOT / "configs" / "paper.toml")
    sim = config.simulate
    physical = sim.base_physical()
    fs = sim.sensor.sample_rate
    kept = (sim.revolutions - sim.transient_revolutions) / physical.shaft_frequency * fs
    window = round(15 * fs / physical.shaft_frequency) + 15000
    assert kept >= window * 2.5  # start, +1/2, +1, +3/2 windows


def test_dataset_is_byte_identical_and_round_trips(small_config: Path, tmp_path: Path):
    config, raw = load_config(small_config)
    first = simulate_dataset(config, raw, tmp_path / "a", jobs=2)
    second = simulate_dataset(config, raw, tmp_path / "b", jobs=1)
    assert first == second
    files = sorted(p.name for p in (tmp_path / "a").glob("*.mcap"))
    assert len(files) == 4
    for name in files:
        assert _digest(tmp_path / "a" / name) == _digest(tmp_path / "b" / name)
    for entry in first["recordings"]:
        assert entry["sha256"] == _digest(tmp_path / "a" / entry["file"])
    assert (tmp_path / "a" / "manifest.json").read_bytes() == (tmp_path / "b" / "manifest.json").read_bytes()

    rec = read_recording(tmp_path / "a" / "first-sev13-turbulent-r0-cracked.mcap")
    assert set(rec.signals) == {"acceleration", "torque", "mesh_stiffness", "shaft_angle", "tacho"}
    acc = rec.signals["acceleration"]
    assert acc.unit == "m/s^2" and math.isclose(acc.sample_rate, 50000.0)
    labels = rec.metadata["gearcm.labels"]
    assert labels["health"] == "cracked" and labels["wind"] == "turbulent"
    # Both parameterisations are recorded and consistent with each other.
    phys = {k: json.loads(v) for k, v in rec.metadata["gearcm.parameters.physical"].items()}
    dimless = {k: json.loads(v) for k, v in rec.metadata["gearcm.parameters.dimensionless"].items()}
    physical = GearPairPhysical(**{k: tuple(v) if isinstance(v, list) else v for k, v in phys.items()})
    assert physical.to_groups() == GearPairGroups(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in dimless.items()}
    )
    assert rec.attachments["config.toml"][1] == raw
    assert rec.metadata["gearcm.provenance"]["config_hash"] == first["dataset"]["config_hash"]
    # The stored stiffness shows the crack: once per revolution, down by 13 %.
    stiffness = np.asarray(rec.signals["mesh_stiffness"].samples)
    k_healthy = np.asarray(
        read_recording(tmp_path / "a" / "first-sev13-turbulent-r0-healthy.mcap").signals["mesh_stiffness"].samples
    )
    ratio = stiffness / k_healthy
    assert 0.86 < ratio.min() < 0.88 and ratio.max() == 1.0
    # Turbulent torque fluctuates about the mean torque; steady torque does not.
    torque = np.asarray(rec.signals["torque"].samples)
    steady = np.asarray(read_recording(tmp_path / "a" / "first-sev13-steady-r0-cracked.mcap").signals["torque"].samples)
    assert np.ptp(steady) == 0 and np.std(torque) > 0
    assert abs(np.mean(torque) - physical.mean_torque) < 0.5 * np.std(torque) + 1e-9


def test_sensor_noise_has_the_requested_snr(small_config: Path, tmp_path: Path):
    config, raw = load_config(small_config)
    clean = parse_config(
        {
            **json.loads(json.dumps(config.model_dump(mode="json"))),
            "simulate": {
                **config.model_dump(mode="json")["simulate"],
                "sensor": {**config.model_dump(mode="json")["simulate"]["sensor"], "snr_db": None},
            },
        }
    )
    simulate_dataset(config, raw, tmp_path / "noisy", jobs=1)
    simulate_dataset(clean, raw, tmp_path / "clean", jobs=1)
    name = "first-sev13-steady-r0-healthy.mcap"
    noisy = np.asarray(read_recording(tmp_path / "noisy" / name).signals["acceleration"].samples)
    signal = np.asarray(read_recording(tmp_path / "clean" / name).signals["acceleration"].samples)
    noise = noisy - signal
    snr = 10 * np.log10(np.mean(signal**2) / np.mean(noise**2))
    assert abs(snr - 30.0) < 0.2  # ~10^4 samples: the power estimate is good to ~1 %
    assert abs(np.mean(noise)) < 4 * np.std(noise) / np.sqrt(noise.size)


def test_reference_workflow_config_reproduces_the_published_rms(tmp_path: Path):
    config, raw = load_config(ROOT / "configs" / "reference-workflow.toml")
    simulate_dataset(config, raw, tmp_path, jobs=1)
    for health, expected in (("healthy", 0.08921), ("cracked", 0.08808)):
        rec = read_recording(tmp_path / f"first-sev13-steady-r0-{health}.mcap")
        scale = float(rec.metadata["gearcm.parameters.derived"]["acceleration_scale_m_s2"])
        acc = np.asarray(rec.signals["acceleration"].samples) / scale
        assert acc.size == 40201
        assert round(float(np.sqrt(np.mean(acc**2))), 5) == expected


@pytest.mark.parametrize(
    "patch, field",
    [
        ("[simulate.scenarios]\nseverities_percent = [-5.0]\n", "simulate.scenarios"),
        ('[simulate]\nmodel = "planetary"\n', "simulate.model"),
        ("[simulate]\nrevolutionz = 3\n", "simulate.revolutionz"),
        ("[simulate.gear_pair]\ndamping_ratio = -1\n", "simulate.gear_pair.damping_ratio"),
        ("[simulate.sensor]\nsample_rate = 0\n", "simulate.sensor.sample_rate"),
        ('[simulate.wind]\nsource = "csv"\n', "simulate.wind"),
        ("[simulate]\nrevolutions = 2\ntransient_revolutions = 3\n", "simulate"),
        ("[simulate.gear_pair]\nstiffness_harmonics = [0.7, 0.5]\n", "stiffness_harmonics"),
    ],
)
def test_bad_configs_are_rejected_naming_the_field(tmp_path: Path, patch: str, field: str):
    path = tmp_path / "bad.toml"
    path.write_text(patch)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(path) in str(info.value) and field in str(info.value)
    result = runner.invoke(app, ["simulate", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert field in result.output and "Traceback" not in result.output
    assert not (tmp_path / "out").exists()


def test_config_file_problems(tmp_path: Path):
    missing = runner.invoke(app, ["config", "validate", str(tmp_path / "nope.toml")])
    assert missing.exit_code == 2 and "not found" in missing.output
    broken = tmp_path / "broken.toml"
    broken.write_text("[simulate\nrevolutions = 3")
    result = runner.invoke(app, ["config", "validate", str(broken)])
    assert result.exit_code == 2 and "not valid TOML" in result.output


def test_cli_tour(small_config: Path, tmp_path: Path):
    assert runner.invoke(app, ["--version"]).output.startswith("gearcm ")
    for command in ([], ["simulate"], ["inspect"], ["export"], ["config"], ["config", "show"]):
        result = runner.invoke(app, [*command, "--help"])
        assert result.exit_code == 0, command
    shown = runner.invoke(app, ["config", "show", str(small_config)])
    assert json.loads(shown.output)["simulate"]["crack"]["angle_deg"] == 67.0  # a default, resolved
    out = tmp_path / "ds"
    result = runner.invoke(app, ["simulate", str(small_config), "--out", str(out), "--jobs", "1"])
    assert result.exit_code == 0, result.output
    mcap = out / "first-sev13-steady-r0-cracked.mcap"
    shown = runner.invoke(app, ["inspect", str(mcap), "--json"])
    summary = json.loads(shown.output)
    assert summary["channels"]["acceleration"]["n_samples"] > 0
    assert summary["metadata"]["gearcm.labels"]["health"] == "cracked"
    samples = np.asarray(read_recording(mcap).signals["acceleration"].samples)
    for suffix in (".npy", ".csv", ".parquet"):
        target = tmp_path / f"acc{suffix}"
        result = runner.invoke(app, ["export", str(mcap), "--channel", "acceleration", "--out", str(target)])
        assert result.exit_code == 0, result.output
        if suffix == ".npy":
            back = np.load(target)
        elif suffix == ".csv":
            back = np.loadtxt(target, delimiter=",", skiprows=1)[:, 1]
        else:
            import pyarrow.parquet as pq

            back = pq.read_table(target).column("acceleration").to_numpy()
        np.testing.assert_array_equal(back, samples)
    bad = runner.invoke(app, ["export", str(mcap), "--channel", "nope", "--out", str(tmp_path / "x.npy")])
    assert bad.exit_code == 1 and "nope" in bad.output and "Traceback" not in bad.output
    # Another config into the same directory is refused rather than mixed in.
    other = tmp_path / "other.toml"
    other.write_text(SMALL.replace("seed = 7", "seed = 8"))
    refused = runner.invoke(app, ["simulate", str(other), "--out", str(out)])
    assert refused.exit_code == 1 and "another config" in refused.output


def test_physical_config_matches_the_dimensionless_one(tmp_path: Path):
    """[simulate.physical] with the SI values that the groups imply gives the same recording."""
    groups_cfg = parse_config(
        {
            "simulate": {
                "revolutions": 3,
                "scenarios": {
                    "severities_percent": [13.0],
                    "wind": ["steady"],
                    "internal_settings": {"first": [0.01, 0.004, 0.002]},
                },
            }
        }
    )
    physical = groups_cfg.simulate.base_physical()
    physical_cfg = parse_config(
        {
            "simulate": {
                "revolutions": 3,
                "scenarios": {
                    "severities_percent": [13.0],
                    "wind": ["steady"],
                    "internal_settings": {"first": [0.01, 0.004, 0.002]},
                },
                "physical": {
                    "inertia_driving": 0.00115,
                    "inertia_driven": 0.00115,
                    "base_radius_driving": 0.05,
                    "base_radius_driven": 0.05,
                    "teeth_driving": 16,
                    "teeth_driven": 16,
                    "mean_mesh_stiffness": 3.8e8,
                    "backlash": 2e-4,
                    "damping_ratio": 0.05,
                    "shaft_speed_rpm": physical.shaft_speed_rpm,
                    "mean_torque": 190.0,
                    "ste_amplitudes": [1e-6, 4e-7, 2e-7],
                },
            }
        }
    )
    a = simulate_dataset(groups_cfg, b"", tmp_path / "groups", jobs=1)
    b = simulate_dataset(physical_cfg, b"", tmp_path / "physical", jobs=1)
    assert [e["file"] for e in a["recordings"]] == [e["file"] for e in b["recordings"]]
    for entry in a["recordings"]:
        x = np.asarray(read_recording(tmp_path / "groups" / entry["file"]).signals["acceleration"].samples)
        y = np.asarray(read_recording(tmp_path / "physical" / entry["file"]).signals["acceleration"].samples)
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-9 * np.abs(x).max())


def test_openfast_torque_enters_with_the_paper_normalisation(tmp_path: Path):
    """Eq. (33): F_t = N (T - mean T)[kN m] / r1 / (k_m b_c), so the gear sees T1 + N dT / 1000.

    With workflow timing a series of M samples is stretched over the simulated window, so
    a torque sine of 3 periods over the file shows 3 periods over the run.
    """
    t = np.linspace(0.0, 60.0, 601)
    hss = np.round(40.0 + 2.0 * np.sin(2 * np.pi * 3 * t / 60.0), 6)  # kN m, as written
    lines = ["Predictions were generated by OpenFAST", "", "Time\tGenTq\tHSShftTq", "(s)\t(kN-m)\t(kN-m)"]
    lines += [f"{a:.3f}\t{b:.6f}\t{b:.6f}" for a, b in zip(t, hss, strict=True)]
    path = tmp_path / "run.out"
    path.write_text("\n".join(lines) + "\n")
    config = parse_config(
        {
            "simulate": {
                "revolutions": 3,
                "transient_revolutions": 0.5,
                "wind": {"source": "openfast", "path": str(path), "channel": "HSShftTq", "torque_scale": 10.0},
                "scenarios": {
                    "severities_percent": [13.0],
                    "wind": ["turbulent"],
                    "internal_settings": {"first": [0.01, 0.004, 0.002]},
                },
            }
        }
    )
    simulate_dataset(config, b"", tmp_path / "ds", jobs=1)
    rec = read_recording(tmp_path / "ds" / "first-sev13-turbulent-r0-healthy.mcap")
    torque = np.asarray(rec.signals["torque"].samples)
    angle = np.asarray(rec.signals["shaft_angle"].samples)
    # The run spans 3 revolutions; stretched, file time 60 s maps onto angle 0 .. 3 * 2 pi.
    file_time = angle / (3 * 2 * np.pi) * 60.0
    expected = 190.0 + 10.0 * (np.interp(file_time, t, hss) - hss.mean())  # kN m * 1e3 / 1e3
    np.testing.assert_allclose(torque, expected, rtol=0, atol=1e-8)
    assert rec.metadata["gearcm.simulation"]["timing"] == "workflow"
