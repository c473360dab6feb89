"""Config files: inheritance (``extends``), ``--set`` overrides, and the SNR scenario axis."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gearcm.pipelines.config import apply_overrides, load_config, parse_override
from gearcm.pipelines.errors import ConfigError
from gearcm.pipelines.formats.mcap import read_recording
from gearcm.pipelines.stages.simulate import plan_recordings, simulate_dataset

ROOT = Path(__file__).resolve().parents[1]

BASE = """
[run]
name = "base"
seed = 3

[simulate]
revolutions = 4
transient_revolutions = 1

[simulate.scenarios]
severities_percent = [13.0]
wind = ["steady"]

[simulate.scenarios.internal_settings]
first = [0.01, 0.004, 0.002]

[simulate.sensor]
sample_rate = 40000.0
outputs = ["acceleration"]
"""


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_extends_lays_the_file_over_its_base(tmp_path):
    _write(tmp_path, "base.toml", BASE)
    child = _write(
        tmp_path, "child.toml", 'extends = "base.toml"\n[run]\nname = "child"\n[simulate.sensor]\nsnr_db = 20.0\n'
    )
    config, raw = load_config(child)
    assert config.run.name == "child" and config.run.seed == 3  # kept from the base
    assert config.simulate.sensor.snr_db == 20.0  # added by the child
    assert config.simulate.sensor.sample_rate == 40000.0  # sibling key kept
    assert raw == child.read_bytes()


def test_extends_cycle_and_missing_base_name_the_file(tmp_path):
    _write(tmp_path, "a.toml", 'extends = "b.toml"\n')
    _write(tmp_path, "b.toml", 'extends = "a.toml"\n')
    with pytest.raises(ConfigError, match="cycle"):
        load_config(tmp_path / "a.toml")
    lonely = _write(tmp_path, "c.toml", 'extends = "nowhere.toml"\n')
    with pytest.raises(ConfigError, match="nowhere.toml: config file not found"):
        load_config(lonely)


def test_set_overrides_parse_toml_values(tmp_path):
    assert parse_override("simulate.revolutions=20") == (["simulate", "revolutions"], 20)
    assert parse_override("simulate.sensor.snr_db=[10, 0]") == (["simulate", "sensor", "snr_db"], [10, 0])
    assert parse_override("run.name=sweep-a") == (["run", "name"], "sweep-a")
    assert parse_override('run.name="x=y"') == (["run", "name"], "x=y")
    base = _write(tmp_path, "base.toml", BASE)
    config, _ = load_config(base, ["simulate.revolutions=6", "simulate.scenarios.wind=['steady', 'turbulent']"])
    assert config.simulate.revolutions == 6 and config.simulate.scenarios.wind == ["steady", "turbulent"]
    assert config.simulate.transient_revolutions == 1  # untouched


@pytest.mark.parametrize(
    "assignment, message",
    [
        ("simulate.revolutions", "expected section.key=value"),
        ("simulate..x=1", "expected section.key=value"),
        ("simulate.revolutions.deep=1", "simulate.revolutions is a value, not a section"),
        ("simulate.revolutionz=3", "simulate.revolutionz: unknown field"),
        ("simulate.revolutions=-2", "simulate.revolutions"),
    ],
)
def test_bad_overrides_name_the_field(tmp_path, assignment, message):
    base = _write(tmp_path, "base.toml", BASE)
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        load_config(base, [assignment])


def test_apply_overrides_does_not_touch_its_input():
    data = {"simulate": {"revolutions": 4}}
    out = apply_overrides(data, ["simulate.revolutions=8"])
    assert data == {"simulate": {"revolutions": 4}} and out["simulate"]["revolutions"] == 8


def test_paper_snr_config_is_the_turbulent_scenarios_at_four_snrs():
    config, _ = load_config(ROOT / "configs" / "paper-snr.toml")
    jobs = plan_recordings(config)
    assert len(jobs) == 9 * 4 * 2
    assert {j.snr_db for j in jobs} == {30.0, 20.0, 10.0, 0.0} and {j.wind for j in jobs} == {"turbulent"}
    by_run: dict = {}
    for job in jobs:
        by_run.setdefault((job.internal_setting, job.severity_percent, job.health), []).append(job)
    for variants in by_run.values():
        assert len(variants) == 4
        assert len({j.wind_seed for j in variants}) == 1  # one physical run ...
        assert len({j.noise_seed for j in variants}) == 4  # ... seen through four noises
        assert {j.labels()["snr_db"] for j in variants} == {"30.0", "20.0", "10.0", "0.0"}


@pytest.mark.parametrize("bad", ["[]", "[10.0, 10.0]", "inf"])
def test_bad_snr_lists_are_refused(tmp_path, bad):
    base = _write(tmp_path, "base.toml", BASE)
    with pytest.raises(ConfigError, match="snr_db"):
        load_config(base, [f"simulate.sensor.snr_db={bad}"])


def test_snr_variants_carry_noise_of_the_stated_power(tmp_path):
    """Noise power = signal power / 10^(SNR/10): measured against the noise-free run."""
    base = _write(tmp_path, "base.toml", BASE)
    clean_cfg, clean_raw = load_config(base)
    noisy_cfg, noisy_raw = load_config(base, ["simulate.sensor.snr_db=[20.0, 0.0]"])
    simulate_dataset(clean_cfg, clean_raw, tmp_path / "clean", jobs=1)
    manifest = simulate_dataset(noisy_cfg, noisy_raw, tmp_path / "noisy", jobs=1)
    assert len(manifest["recordings"]) == 2 * 2
    for health in ("healthy", "cracked"):
        clean = (
            read_recording(tmp_path / "clean" / f"first-sev13-steady-r0-{health}.mcap").signals["acceleration"].samples
        )
        for snr in (20, 0):
            rec = read_recording(tmp_path / "noisy" / f"first-sev13-steady-snr{snr}-r0-{health}.mcap")
            assert rec.metadata["gearcm.labels"]["snr_db"] == f"{float(snr)}"
            noise = rec.signals["acceleration"].samples - clean
            measured = 10 * math.log10(np.mean(clean**2) / np.mean(noise**2))
            assert abs(measured - snr) < 0.2


def test_config_show_and_validate_take_set_overrides():
    from typer.testing import CliRunner

    from gearcm.pipelines.cli import app

    runner = CliRunner()
    paper = str(ROOT / "configs" / "paper.toml")
    shown = runner.invoke(app, ["config", "show", paper, "--set", "simulate.revolutions=20"])
    assert shown.exit_code == 0 and '"revolutions": 20.0' in shown.output
    bad = runner.invoke(app, ["config", "validate", paper, "--set", "simulate.revolutions=-1"])
    assert bad.exit_code == 2 and "simulate.revolutions" in bad.output and "--set" in bad.output
