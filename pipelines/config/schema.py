"""Run configuration: TOML files validated by pydantic models, with field-naming errors.

One file describes a run. ``load_config`` reads and validates it; ``config_hash`` is the
SHA-256 of the resolved values (defaults included), so two files that mean the same run
hash the same.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import TYPE_CHECKING, ClassVar, Literal, get_type_hints

from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from gearcm.features.methods import FeatureParams
from gearcm.features.order_tracking import OrderTrackingParams
from gearcm.features.windows import WindowSpec
from gearcm.pipelines.errors import ConfigError
from gearcm.pipelines.formats.recordings import OPTION_FLAGS, import_option_problems
from gearcm.pipelines.formats.torque import torque_unit_factor
from gearcm.simulate import GearPairGroups, GearPairPhysical, ToothCrack

if TYPE_CHECKING:  # simulate.impact loads numba kernels; configs only need it to build a train
    from gearcm.simulate.impact import ImpactTrain


#: The mark of a field added after gearcm 0.1.0's first datasets: :func:`resolved` leaves it
#: out while it holds its default (every such default is "off"), so that a config written
#: before it keeps its hash, and with it its datasets, caches and history series.
ADDED_LATER: dict = {"omit_at_default": True}


def _raise_field_problems(model: BaseModel, problems) -> None:
    """Raise one ValidationError with an error per (dotted field, message) of ``problems``,
    each located at its field (so the config error names it); nothing when there are none."""
    if not problems:
        return
    details = [
        InitErrorDetails(
            type=PydanticCustomError("value_error", "{message}", {"message": message}),
            loc=tuple(field.split(".")),
            input=None,
        )
        for field, message in problems
    ]
    raise ValidationError.from_exception_data(type(model).__name__, details)


class _Section(BaseModel):
    # allow_inf_nan=False: TOML's nan/inf pass gt/ge bounds (inf > 0) and then crash or hang a stage.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RunSection(_Section):
    name: str = "run"
    seed: int = Field(0, ge=0, description="base seed of every random stream of the run")


class GearPairSection(_Section):
    """The dimensionless groups of eq. (35) (seed 000, Table 3)."""

    damping_ratio: float = Field(0.05, ge=0)
    mesh_frequency_ratio: float = Field(0.5, gt=0)
    mean_load: float = 0.1
    half_backlash: float = Field(1.0, ge=0)
    stiffness_harmonics: list[float] = [0.2, 0.1, 0.05]
    stiffness_phases: list[float] | None = None
    ste_harmonics: list[float] = [0.01, 0.004, 0.002]
    ste_phases: list[float] | None = None
    teeth_driving: int = Field(16, ge=1)
    teeth_driven: int = Field(16, ge=1)


class GeometrySection(_Section):
    """Physical scales used to express dimensionless groups in SI units."""

    inertia_driving: float = Field(0.00115, gt=0)
    inertia_driven: float = Field(0.00115, gt=0)
    base_radius_driving: float = Field(0.05, gt=0)
    base_radius_driven: float = Field(0.05, gt=0)
    mean_mesh_stiffness: float = Field(3.8e8, gt=0)
    length_scale: float = Field(1e-4, gt=0)


class PhysicalSection(_Section):
    """The gear pair in SI units; the dimensionless groups are derived from it."""

    inertia_driving: float = Field(gt=0)
    inertia_driven: float = Field(gt=0)
    base_radius_driving: float = Field(gt=0)
    base_radius_driven: float = Field(gt=0)
    teeth_driving: int = Field(ge=1)
    teeth_driven: int = Field(ge=1)
    mean_mesh_stiffness: float = Field(gt=0)
    backlash: float = Field(gt=0)
    damping_ratio: float = Field(ge=0)
    shaft_speed_rpm: float = Field(gt=0)
    mean_torque: float
    stiffness_harmonics: list[float] = [0.2, 0.1, 0.05]
    stiffness_phases: list[float] | None = None
    ste_amplitudes: list[float] = [1e-6, 4e-7, 2e-7]
    ste_phases: list[float] | None = None
    length_scale: float | None = Field(None, gt=0)


class CrackSection(_Section):
    angle_deg: float = 67.0
    tooth: int | None = Field(None, ge=0)
    gear: Literal["driving", "driven"] = "driving"
    recovery_mesh_periods: float = Field(25.0 / (4.0 * math.pi), gt=0)
    placement: Literal["exact", "workflow"] = "exact"
    root_crack_angle_deg: float = Field(
        45.0,
        gt=0,
        lt=90,
        description="deg: a crack depth's direction from the tooth centre line (crack_depths_mm)",
        json_schema_extra=ADDED_LATER,
    )


class WindSection(_Section):
    """Turbulent input torque: its source, its timing and the paper's normalisation N."""

    source: Literal["kaimal", "openfast", "csv"] = "kaimal"
    timing: Literal["workflow", "physical"] = "workflow"
    torque_scale: float = Field(10.0, ge=0, description="N of eq. (33), on torque in kN m")
    start_time: float = Field(0.0, ge=0, description="s into the series (physical timing)")
    mean_speed: float = Field(15.0, gt=0, description="hub-height mean wind speed, m/s")
    turbulence_class: Literal["A+", "A", "B", "C"] = "A"
    duration: float = Field(600.0, gt=0, description="s of wind simulated")
    time_step: float = Field(0.05, gt=0, description="s")
    hub_height: float = Field(90.0, gt=0)
    path: str | None = None
    channel: str = "HSShftTq"
    time_column: str = "time"
    torque_unit: str = "N m"

    @field_validator("torque_unit")
    @classmethod
    def _known_torque_unit(cls, value: str) -> str:
        torque_unit_factor(value)  # ValueError: names the unit and the accepted spellings
        return value

    @model_validator(mode="after")
    def _file_source_needs_path(self) -> WindSection:
        if self.source in ("openfast", "csv") and not self.path:
            raise ValueError(f"source = {self.source!r} needs path = the torque file")
        return self


QUALITY_PATTERN = r"^(ideal|custom|iso([1-9]|1[01]))$"


class GearErrorsSection(_Section):
    """Manufacturing errors of one gear (quality = "custom"; docs/manufacturing.md)."""

    runout_um: float = Field(0.0, ge=0, description="eccentricity e of the base circle, um (radial run-out F_r = 2 e)")
    runout_phase_deg: float | None = Field(None, description="deg; none: drawn from the gear's seed")
    pitch_deviation_rms_um: float = Field(0.0, ge=0, description="rms of the single pitch deviations, um")
    profile_deviation_rms_um: float = Field(0.0, ge=0, description="rms of the per-tooth profile errors, um")


class ManufacturingSection(_Section):
    """``[simulate.manufacturing]``: healthy-gear errors. ``quality`` names of the scenario
    grid choose them: "ideal" (perfect gears), "isoN" (ISO 1328 accuracy grade N, from the
    gear's module and reference diameter) or "custom" (the two tables below). Each gear of
    each realisation draws its pitch and profile errors from its own seed; the healthy and
    cracked twins share them."""

    pressure_angle_deg: float = Field(20.0, gt=0, lt=45, description="deg")
    contact_ratio: float = Field(1.5, ge=1, le=2, description="transverse contact ratio: the tooth-to-tooth transition")
    coverage: float = Field(3.0, gt=0, description="an ISO grade's per-tooth tolerance over the rms of the deviations")
    runout_fraction: float = Field(
        1.0 / 3.0, ge=0, description="an ISO gear's eccentricity as a fraction of its limit F_rT / 2"
    )
    driving: GearErrorsSection = GearErrorsSection()
    driven: GearErrorsSection = GearErrorsSection()


class DrivetrainSection(_Section):
    """``[simulate.drivetrain]``: the two-mass torsional drivetrain that sets the shaft
    speed when the scenario's speed is "variable" (NREL 5-MW values, Jonkman et al. 2009,
    Table 5-1; docs/drivetrain.md). The gear pair turns at its nominal speed times the
    generator speed over its steady value at the mean wind speed."""

    rotor_inertia: float = Field(38_759_227.0, gt=0, description="kg m^2 about the low-speed shaft")
    generator_inertia: float = Field(534.116, gt=0, description="kg m^2 about the high-speed shaft")
    shaft_stiffness: float = Field(867_637_000.0, gt=0, description="N m/rad, low-speed shaft")
    shaft_damping: float = Field(6_215_000.0, ge=0, description="N m s/rad, low-speed shaft")
    output_step: float = Field(
        0.002,
        gt=0,
        description="s between the speed samples handed to the gear pair; divides wind.time_step or is a multiple of it",
    )


class StructuralModeSection(_Section):
    frequency_hz: float = Field(gt=0)
    damping_ratio: float = Field(gt=0, lt=1)
    gain: float = Field(description="dimensionless (docs/path.md)")


class PathSection(_Section):
    """``[simulate.path]``: the transmission path from the mesh to the sensor (docs/path.md):
    a sum of damped structural modes, or an impulse response read from a file."""

    modes: list[StructuralModeSection] = []
    impulse_response: str | None = Field(
        None, description="a text/CSV file of the impulse response at the sensor rate, one value per line"
    )
    direct_gain: float = 0.0

    @model_validator(mode="after")
    def _one_description(self) -> PathSection:
        if self.impulse_response is not None and self.modes:
            raise ValueError("give either modes or impulse_response, not both")
        if self.impulse_response is None and not self.modes and self.direct_gain == 0.0:
            raise ValueError("the path passes nothing: give modes, an impulse_response or a direct_gain")
        return self


class SourcesSection(_Section):
    """``[simulate.sources]``: other sources the sensor sees (docs/path.md)."""

    stage_mesh_order: float | None = Field(None, gt=0, description="a second stage's mesh, in driving-shaft orders")
    stage_mesh_amplitude: float = Field(0.0, ge=0, description="m/s^2 at its first harmonic")
    bearing_noise_rms: float = Field(0.0, ge=0, description="m/s^2")
    bearing_noise_band_hz: tuple[float, float] = (2000.0, 10000.0)

    @model_validator(mode="after")
    def _band(self) -> SourcesSection:
        low, high = self.bearing_noise_band_hz
        if not 0 < low < high:
            raise ValueError(
                f"bearing_noise_band_hz: expected 0 < low < high Hz, got {list(self.bearing_noise_band_hz)}"
            )
        if self.stage_mesh_amplitude > 0 and self.stage_mesh_order is None:
            raise ValueError("stage_mesh_amplitude is set but stage_mesh_order is not: give the stage's mesh order")
        return self


class ScenarioGridSection(_Section):
    """The scenario grid of seed 000, Appendix A.2: settings x severities x wind, and the
    axes of the realistic benchmark: manufacturing quality, shaft speed, crack depth."""

    internal_settings: dict[str, list[float]] = {
        "first": [0.01, 0.004, 0.002],
        "second": [0.02, 0.001, 0.009],
        "third": [0.003, 0.002, 0.004],
    }
    severities_percent: list[float] = [10.0, 13.0, 16.0]
    crack_depths_mm: list[float] | None = Field(
        None,
        description="crack depths (mm) instead of severities: the potential-energy mesh-stiffness model "
        "(docs/crack-stiffness.md) gives each its stiffness profile and severity",
        json_schema_extra=ADDED_LATER,
    )
    wind: list[Literal["steady", "turbulent"]] = ["steady", "turbulent"]
    quality: list[str] = Field(
        ["ideal"],
        description="manufacturing quality: ideal, custom or isoN (ISO 1328 grade)",
        json_schema_extra=ADDED_LATER,
    )
    speed: list[Literal["constant", "variable"]] = Field(
        ["constant"],
        description="variable: the drivetrain sets the speed under turbulent wind",
        json_schema_extra=ADDED_LATER,
    )

    @field_validator("quality", "speed")
    @classmethod
    def _distinct(cls, values: list[str]) -> list[str]:
        if not values or len(set(values)) != len(values):
            raise ValueError("give distinct values, at least one")
        return values

    @field_validator("quality")
    @classmethod
    def _known_quality(cls, values: list[str]) -> list[str]:
        for name in values:
            if not re.match(QUALITY_PATTERN, name):
                raise ValueError(f"{name!r} is not 'ideal', 'custom' or 'iso1'..'iso11' (an ISO 1328 grade)")
        return values

    @model_validator(mode="after")
    def _check(self) -> ScenarioGridSection:
        for s in self.severities_percent:
            if not 0 < s < 100:
                raise ValueError(f"severities_percent: each severity must be in (0, 100) %, got {s}")
        for depth in self.crack_depths_mm or []:
            if not 0 < depth < 50:
                raise ValueError(f"crack_depths_mm: each depth must be in (0, 50) mm, got {depth}")
        if self.crack_depths_mm is not None and not self.crack_depths_mm:
            raise ValueError("crack_depths_mm: give at least one depth, or leave it out")
        if not self.internal_settings:
            raise ValueError("internal_settings: give at least one setting")
        if not self.wind:
            raise ValueError("wind: give at least one of 'steady', 'turbulent'")
        return self


class SensorSection(_Section):
    sample_rate: float | None = Field(None, gt=0, description="Hz; none: the grid rate")
    snr_db: float | list[float] | None = Field(
        None,
        description="sensor SNR in dB (eq.: noise power = signal power / 10^(snr/10)); a list makes "
        "it a scenario axis (one recording per SNR, same physics); none: noise-free",
    )
    tacho_pulses_per_revolution: int = Field(1, ge=1)
    outputs: list[
        Literal["acceleration", "torque", "mesh_stiffness", "shaft_angle", "tacho", "transmission_error", "mesh_force"]
    ] = ["acceleration", "torque", "mesh_stiffness", "shaft_angle", "tacho"]

    @model_validator(mode="after")
    def _check_snr(self) -> SensorSection:
        if isinstance(self.snr_db, list):
            if not self.snr_db:
                raise ValueError("snr_db: give at least one SNR, or leave it out for noise-free recordings")
            if len(set(self.snr_db)) != len(self.snr_db):
                raise ValueError(f"snr_db: the SNRs must be distinct, got {self.snr_db}")
        for snr in self.snr_levels:
            if snr is not None and not math.isfinite(snr):
                raise ValueError(f"snr_db: must be finite (leave it out for noise-free recordings), got {snr}")
        return self

    @property
    def snr_levels(self) -> list[float | None]:
        """The SNR of each sensor variant; [None] for noise-free recordings."""
        if isinstance(self.snr_db, list):
            return list(self.snr_db)
        return [self.snr_db]


class ImpactSection(_Section):
    """``[simulate.impact]``: physical parameters (SI) and loads of the four-inertia
    impact-meshing train of seed 001 (docs/impact.md); see simulate.impact."""

    inertia_drive: float = Field(gt=0, description="kg m^2")
    inertia_gear1: float = Field(gt=0, description="kg m^2")
    inertia_gear2: float = Field(gt=0, description="kg m^2")
    inertia_load: float = Field(gt=0, description="kg m^2")
    base_radius_gear1: float = Field(gt=0, description="m")
    base_radius_gear2: float = Field(gt=0, description="m")
    teeth_gear1: int = Field(ge=1)
    teeth_gear2: int = Field(ge=1)
    mesh_stiffness_mean: float = Field(gt=0, description="k0, N/m")
    mesh_stiffness_amplitude: float = Field(ge=0, description="kw, N/m")
    mesh_stiffness_phase: float = 0.0
    shaft_stiffness_drive: float = Field(gt=0, description="N m/rad")
    shaft_stiffness_load: float = Field(gt=0, description="N m/rad")
    damping_ratio_mesh: float = Field(ge=0)
    damping_ratio_drive_shaft: float = Field(ge=0)
    damping_ratio_load_shaft: float = Field(ge=0)
    backlash: float = Field(ge=0, description="total 2b, m")
    restitution: float = Field(0.56, ge=0, le=1)
    chatter_tolerance: float = Field(1e-3, gt=0, lt=1)
    shaft_speed_rpm: float = Field(gt=0)
    drive_torque: float = 400.0
    load_torque: float = 400.0
    drive_fluctuation: float = 0.0
    load_fluctuation: float = 0.0
    fluctuation_order: float = Field(1.0, gt=0, description="fluctuation frequency / shaft frequency")
    fluctuation_phase: float = 0.0

    @model_validator(mode="after")
    def _stiffness_positive(self) -> ImpactSection:
        if self.mesh_stiffness_amplitude >= self.mesh_stiffness_mean:
            raise ValueError("mesh_stiffness_amplitude must be below mesh_stiffness_mean (k(t) > 0)")
        return self

    def train(self, **overrides) -> ImpactTrain:
        from gearcm.simulate.impact import ImpactTrain

        return ImpactTrain(**{**self.model_dump(), **overrides})


class LoadStudySection(_Section):
    speed_rpm: float = Field(7200.0, gt=0)
    drive_torques: list[float] = [400.0, 500.0, 600.0]
    drive_fluctuations: list[float] = [4.0, 40.0, 100.0]
    load_fluctuation: float = 4.0
    # Start-up statistics are averaged over this many initial mesh phases, equally spaced:
    # the start-up impact sequence is sensitive to where in the mesh cycle the loads come on.
    mesh_phases: int = Field(8, ge=1)


class DynamicsSection(_Section):
    """``[dynamics]`` (``gearcm dynamics``): the speed study: speeds of interest, sweep, run lengths and analysis settings."""

    speeds_rpm: list[float] = [1000.0, 17550.0, 19000.0]
    sweep_min_rpm: float = Field(5000.0, gt=0)
    sweep_max_rpm: float = Field(40000.0, gt=0)
    sweep_count: int = Field(200, ge=2)
    transient_mesh_periods: int = Field(10000, ge=0)
    kept_mesh_periods: int = Field(400, ge=8)
    lyapunov_mesh_periods: int = Field(400, ge=10)
    lyapunov_separation: float = Field(1e-5, gt=0, lt=1)
    spectrum_mesh_periods: int = Field(256, ge=8)
    startup_mesh_periods: int = Field(300, ge=1)
    max_period: int = Field(32, ge=1)
    period_tolerance: float = Field(1e-4, gt=0)
    chaos_threshold: float = Field(0.01, gt=0)
    min_samples_per_mesh: int = Field(32, ge=4)
    steps_per_natural_period: int = Field(32, ge=8)
    waterfall_count: int = Field(36, ge=2)
    restitution: float | None = Field(None, ge=0, le=1, description="overrides simulate.impact.restitution")
    load_study: LoadStudySection | None = None

    @model_validator(mode="after")
    def _check(self) -> DynamicsSection:
        if self.sweep_max_rpm <= self.sweep_min_rpm:
            raise ValueError("sweep_max_rpm must exceed sweep_min_rpm")
        if not self.speeds_rpm:
            raise ValueError("speeds_rpm: give at least one speed")
        for s in self.speeds_rpm:
            if not (math.isfinite(s) and s > 0):
                raise ValueError(f"speeds_rpm: each speed must be > 0 r/min, got {s}")
        return self


class SimulateSection(_Section):
    model: Literal["gear_pair", "impact"] = "gear_pair"
    realisations: int = Field(1, ge=1, le=10_000, description="turbulence seeds per scenario")
    revolutions: float = Field(5.0, gt=0, description="driving-gear revolutions simulated from rest")
    transient_revolutions: float = Field(1.0, ge=0)
    record_samples: int | None = Field(None, ge=1)
    # RK4 is stable for h * omega < 2.78; omega <= sqrt(1 + sum |k_j|) < 1.42 here, so a bound of 1
    # keeps the fixed-step integration stable (larger steps blow up to finite garbage, ~1e200).
    max_step: float = Field(0.015005, gt=0, le=1.0, description="largest grid step, dimensionless")
    substeps: int = Field(1, ge=1)
    gear_pair: GearPairSection | None = None
    geometry: GeometrySection = GeometrySection()
    physical: PhysicalSection | None = None
    crack: CrackSection = CrackSection()
    wind: WindSection = WindSection()
    scenarios: ScenarioGridSection = ScenarioGridSection()
    sensor: SensorSection = SensorSection()
    impact: ImpactSection | None = None
    manufacturing: ManufacturingSection = Field(ManufacturingSection(), json_schema_extra=ADDED_LATER)
    drivetrain: DrivetrainSection = Field(DrivetrainSection(), json_schema_extra=ADDED_LATER)
    path: PathSection | None = Field(None, json_schema_extra=ADDED_LATER)
    sources: SourcesSection | None = Field(None, json_schema_extra=ADDED_LATER)

    @model_validator(mode="after")
    def _check(self) -> SimulateSection:
        if self.model == "impact" and self.impact is None:
            raise ValueError("model = 'impact' needs a [simulate.impact] table (see configs/impact-paper.toml)")
        if self.model != "impact" and self.impact is not None:
            raise ValueError("[simulate.impact] is only read with model = 'impact'")
        if self.gear_pair is not None and self.physical is not None:
            raise ValueError("give either [simulate.gear_pair] (dimensionless) or [simulate.physical], not both")
        if self.transient_revolutions >= self.revolutions:
            raise ValueError("transient_revolutions must be smaller than revolutions")
        realistic = (
            self.scenarios.quality != ["ideal"]
            or self.scenarios.speed != ["constant"]
            or self.scenarios.crack_depths_mm is not None
            or self.path is not None
            or self.sources is not None
        )
        if self.model == "impact" and realistic:
            raise ValueError(
                "quality, speed, crack_depths_mm, [simulate.path] and [simulate.sources] are gear_pair features"
            )
        _raise_field_problems(self, self._realistic_problems())
        return self

    def _realistic_problems(self) -> list[tuple[str, str]]:
        """(field, message) of each inconsistency of the realistic effects with the rest."""
        problems = []
        w, rate = self.wind, self.sensor.sample_rate
        variable = "variable" in self.scenarios.speed and "turbulent" in self.scenarios.wind
        if variable:
            if w.source != "kaimal":
                problems.append(("wind.source", "speed 'variable' needs 'kaimal': the drivetrain takes wind speed"))
            if w.timing != "physical":
                problems.append(("wind.timing", "speed 'variable' needs 'physical': the speed follows real time"))
            ratio = w.time_step / self.drivetrain.output_step
            if not any(abs(r - round(r)) < 1e-9 and round(r) >= 1 for r in (ratio, 1.0 / ratio)):
                problems.append(
                    (
                        "drivetrain.output_step",
                        f"{self.drivetrain.output_step} s must divide wind.time_step = {w.time_step} s",
                    )
                )
        if "turbulent" in self.scenarios.wind and w.source == "kaimal":
            from gearcm.simulate.wind import NREL5MW

            low, high = NREL5MW.cut_in_wind_speed, NREL5MW.cut_out_wind_speed
            if not low <= w.mean_speed <= high:
                problems.append(
                    ("wind.mean_speed", f"must be within the turbine's {low:g}-{high:g} m/s, got {w.mean_speed}")
                )
        if self.model == "gear_pair" and "turbulent" in self.scenarios.wind and w.timing == "physical":
            try:
                physical = self.base_physical()
            except ValueError:
                physical = None  # named by the stage that builds it
            if physical is not None and w.source == "kaimal":
                run = self.revolutions * physical.to_groups().revolution_period() / physical.natural_frequency
                if w.start_time + run > w.duration:
                    problems.append(
                        (
                            "wind.duration",
                            f"{w.duration} s of wind; start_time + the run need {w.start_time + run:.6g} s",
                        )
                    )
        if (
            "custom" in self.scenarios.quality
            and self.manufacturing.driving == self.manufacturing.driven == GearErrorsSection()
        ):
            problems.append(
                ("manufacturing", "quality 'custom' needs errors in [simulate.manufacturing.driving] or .driven")
            )
        if self.path is not None:
            if self.path.impulse_response is not None and rate is None:
                problems.append(("path.impulse_response", "is sampled at sensor.sample_rate: set sensor.sample_rate"))
            for i, mode in enumerate(self.path.modes):
                if rate is not None and mode.frequency_hz >= rate / 2:
                    problems.append(
                        (
                            f"path.modes.{i}.frequency_hz",
                            f"{mode.frequency_hz} Hz is above the Nyquist frequency {rate / 2:g} Hz",
                        )
                    )
        if self.sources is not None and rate is not None and self.sources.bearing_noise_band_hz[1] >= rate / 2:
            problems.append(("sources.bearing_noise_band_hz", f"must end below the Nyquist frequency {rate / 2:g} Hz"))
        return problems

    def base_physical(self) -> GearPairPhysical:
        """The physical gear pair before the scenario grid sets its internal excitation."""
        if self.physical is not None:
            p = self.physical
            fields = p.model_dump()
            fields["stiffness_harmonics"] = tuple(p.stiffness_harmonics)
            fields["stiffness_phases"] = tuple(p.stiffness_phases or [0.0] * len(p.stiffness_harmonics))
            fields["ste_amplitudes"] = tuple(p.ste_amplitudes)
            fields["ste_phases"] = tuple(p.ste_phases or [0.0] * len(p.ste_amplitudes))
            return GearPairPhysical(**fields)
        g = self.gear_pair or GearPairSection()
        groups = GearPairGroups(
            damping_ratio=g.damping_ratio,
            mesh_frequency_ratio=g.mesh_frequency_ratio,
            mean_load=g.mean_load,
            half_backlash=g.half_backlash,
            stiffness_harmonics=tuple(g.stiffness_harmonics),
            stiffness_phases=tuple(g.stiffness_phases or [0.0] * len(g.stiffness_harmonics)),
            ste_harmonics=tuple(g.ste_harmonics),
            ste_phases=tuple(g.ste_phases or [0.0] * len(g.ste_harmonics)),
            teeth_driving=g.teeth_driving,
            teeth_driven=g.teeth_driven,
        )
        return GearPairPhysical.from_groups(groups, **self.geometry.model_dump())

    def tooth_crack(self, severity_percent: float) -> ToothCrack:
        c = self.crack
        return ToothCrack(
            severity=severity_percent / 100.0,
            angle_deg=c.angle_deg,
            recovery_mesh_periods=c.recovery_mesh_periods,
            gear=c.gear,
            tooth=c.tooth,
            placement=c.placement,
        )


class WindowsSection(_Section):
    """Table 5 windows: delay in input-shaft revolutions, extra length in samples or seconds."""

    delay_revolutions: float = Field(15.0, gt=0)
    extra_samples: int | None = Field(None, ge=0, description="default 15,000 (Table 5)")
    extra_seconds: float | None = Field(None, ge=0)
    levels: int = Field(8, ge=1, le=16)
    overlap: float = Field(0.5, ge=0, lt=1)

    @model_validator(mode="after")
    def _one_extra(self) -> WindowsSection:
        if self.extra_samples is not None and self.extra_seconds is not None:
            raise ValueError("give one of extra_samples and extra_seconds, not both")
        return self

    def spec(self):
        if self.extra_seconds is not None:
            extra = {"extra_samples": None, "extra_seconds": self.extra_seconds}
        else:
            extra = {"extra_samples": 15000 if self.extra_samples is None else self.extra_samples}
        return WindowSpec(delay_revolutions=self.delay_revolutions, levels=self.levels, overlap=self.overlap, **extra)


class WaveletSection(_Section):
    wavelet: str = "db8"
    mode: str = "symmetric"

    @model_validator(mode="after")
    def _known(self) -> WaveletSection:
        import pywt

        if self.wavelet not in pywt.wavelist(kind="discrete"):
            raise ValueError(f"wavelet: unknown discrete wavelet {self.wavelet!r} (see pywt.wavelist())")
        if self.mode not in pywt.Modes.modes:
            raise ValueError(f"mode: unknown signal extension mode {self.mode!r}; one of {pywt.Modes.modes}")
        return self


class MrDMDSection(_Section):
    max_cycles: float = Field(1.0, gt=0)
    rank: int | None = Field(None, ge=1)
    nyquist_factor: float | None = Field(4.0, ge=1)


class _LibraryParamsSection(_Section):
    """A section whose fields are those of a frozen dataclass of the library (same names,
    types and defaults), checked by its ``__post_init__``: one definition, no copy to drift."""

    params_type: ClassVar[type]

    @model_validator(mode="after")
    def _checked_by_the_library(self):
        try:
            self.params()
        except ValueError as error:  # the library's messages start with the field's name
            name = str(error).split(" ", 1)[0]
            if name not in type(self).model_fields:
                raise
            _raise_field_problems(self, [(name, str(error))])
        return self

    def params(self):
        """The section as the library's dataclass."""
        return self.params_type(**self.model_dump())


def _library_section(name: str, params_type: type, doc: str) -> type[_LibraryParamsSection]:
    hints = get_type_hints(params_type)
    fields = {f.name: (hints[f.name], f.default) for f in dataclasses.fields(params_type)}
    section = create_model(name, __base__=_LibraryParamsSection, __module__=__name__, __doc__=doc, **fields)
    section.params_type = params_type
    return section


OrderTrackingSection = _library_section(
    "OrderTrackingSection",
    OrderTrackingParams,
    """``[features.tsa.order_tracking]``: the settings of tacholess order tracking, the fields
    of :class:`gearcm.features.order_tracking.OrderTrackingParams` (docs/order-tracking.md).""",
)


class TSASection(_Section):
    """``[features.tsa]``: the TSA's angle grid and order filters, and where the shaft angle
    of each recording comes from (docs/features.md, "The shaft angle")."""

    points_per_revolution: int | None = Field(None, ge=4)
    shaft_harmonics: int = Field(2, ge=0)
    sidebands: int = Field(1, ge=0)
    angle_source: Literal["auto", "tacho", "shaft_angle", "tracked", "nominal"] = Field(
        "auto",
        description="auto: the recorded shaft_angle, else the tacho channel, else tracked from a mesh harmonic "
        "(nominal speed when no ridge is clear); or force one",
        json_schema_extra=ADDED_LATER,
    )
    tacho_pulses_per_revolution: int = Field(
        1,
        ge=1,
        description="pulses per revolution of a tacho channel whose recording does not say (gearcm.import metadata, "
        "or a simulation's simulate.sensor)",
        json_schema_extra=ADDED_LATER,
    )
    tracking_channel: str | None = Field(
        None,
        description="the channel order tracking reads; none: the first of features.channels",
        json_schema_extra=ADDED_LATER,
    )
    order_tracking: OrderTrackingSection = Field(  # type: ignore[valid-type]
        default_factory=OrderTrackingSection, json_schema_extra=ADDED_LATER
    )

    def tracking_params(self):
        """``[features.tsa.order_tracking]`` as :class:`gearcm.features.order_tracking.OrderTrackingParams`."""
        return self.order_tracking.params()


class EMDSection(_Section):
    max_imfs: int = Field(8, ge=1)


FeatureMethod = Literal["mrdmd", "wavelet", "fourier", "tsa", "emd"]


#: The channel analysed by default (and ``features.signal``'s default).
DEFAULT_SIGNAL = "acceleration"


class FeaturesSection(_Section):
    """``[features]``: the channels analysed and every method's settings (docs/features.md).

    ``channels`` (or the older ``signal``, the one-channel case) names the channels of each
    recording whose features are computed; left out, the ``acceleration`` channel, or the
    recording's only vibration channel. With several, each feature column is prefixed by its
    channel (``sensor_1.wavelet.3.energy``)."""

    signal: str = DEFAULT_SIGNAL
    channels: list[str] | None = Field(
        None,
        description="channels analysed, each with every method; none: 'acceleration', or the only vibration channel",
        json_schema_extra=ADDED_LATER,
    )
    methods: list[FeatureMethod] = ["mrdmd", "wavelet", "fourier", "tsa", "emd"]
    singular_values: int = Field(3, ge=0)
    save_components: bool = False
    windows: WindowsSection = WindowsSection()
    wavelet: WaveletSection = WaveletSection()
    mrdmd: MrDMDSection = MrDMDSection()
    tsa: TSASection = TSASection()
    emd: EMDSection = EMDSection()

    @field_validator("channels")
    @classmethod
    def _channel_names(cls, value: list[str] | None) -> list[str] | None:
        from gearcm.detect.features import channel_name_problem

        if value is None:
            return value
        if not value:
            raise ValueError("give at least one channel, or leave channels out for the default")
        for name in value:
            if (problem := channel_name_problem(name)) is not None:
                raise ValueError(problem)
        if len(set(value)) != len(value):
            raise ValueError(f"a channel is listed twice: {value}")
        return value

    @model_validator(mode="after")
    def _some_method(self) -> FeaturesSection:
        if not self.methods:
            raise ValueError("methods: give at least one feature method")
        if self.channels is not None and self.signal != DEFAULT_SIGNAL:
            _raise_field_problems(
                self, [("channels", "give either channels or the older signal (one channel), not both")]
            )
        return self

    def configured_channels(self) -> list[str] | None:
        """The channels the config names (``channels``, or ``[signal]`` for another signal
        than the default); None for the default, each recording's: ``acceleration``, or its
        only vibration channel. By value, not by what the file spelt out, so that a resolved
        config (which spells every default) means the same run."""
        if self.channels is not None:
            return list(self.channels)
        return [self.signal] if self.signal != DEFAULT_SIGNAL else None

    def params(self):
        """The section as the frozen :class:`gearcm.features.FeatureParams` of the library."""
        return FeatureParams(
            methods=tuple(self.methods),
            windows=self.windows.spec(),
            singular_values=self.singular_values,
            wavelet=self.wavelet.wavelet,
            wavelet_mode=self.wavelet.mode,
            mrdmd_max_cycles=self.mrdmd.max_cycles,
            mrdmd_rank=self.mrdmd.rank,
            mrdmd_nyquist_factor=self.mrdmd.nyquist_factor,
            tsa_points_per_revolution=self.tsa.points_per_revolution,
            tsa_shaft_harmonics=self.tsa.shaft_harmonics,
            tsa_sidebands=self.tsa.sidebands,
            emd_max_imfs=self.emd.max_imfs,
        )


DEFAULT_DETECTORS = [
    "logistic",
    "random_forest",
    "svm",
    "isolation_forest",
    "mahalanobis",
    "lof",
    "one_class_svm",
    "threshold",
]
DEFAULT_FEATURE_SETS = ["mrdmd", "wavelet", "fourier", "tsa", "emd"]


def _default_protocols() -> list[str]:
    from gearcm.detect.evaluation import PROTOCOLS  # gearcm.detect loads scikit-learn: only when validating

    return list(PROTOCOLS)


class DetectSection(_Section):
    """The ``[detect]`` table of a run config."""

    detectors: list[str] = Field(default_factory=lambda: list(DEFAULT_DETECTORS))
    feature_sets: list[str] = Field(default_factory=lambda: list(DEFAULT_FEATURE_SETS))
    protocols: list[str] = Field(default_factory=_default_protocols)
    n_boot: int = Field(1000, ge=0)
    seed: int = Field(0, ge=0)
    false_alarm_rate: float = Field(0.05, gt=0, lt=1)
    train_within: list[str] = Field(
        [],
        description="label names (without 'label.'), e.g. ['quality', 'snr_db']: the detectability map's "
        "detectors are trained and tested within each combination of their values; empty: the map reads the "
        "evaluation over all windows",
        json_schema_extra=ADDED_LATER,
    )
    grouping: Literal["recording", "inputs"] = Field(
        "recording",
        description="the unit no split divides: a physical recording, or all recordings of one (setting, wind, "
        "realisation), healthy and cracked together (needed when each realisation is its own gearbox: docs/benchmark.md)",
        json_schema_extra=ADDED_LATER,
    )
    threshold_feature: str | None = "wavelet.3.damage_index"
    condition: list[str] = Field(
        [],
        description="numeric label names (without 'label.'), e.g. ['load_percent']: every detector learns from the "
        "healthy training windows how each feature moves with them and scores the deviation from that baseline "
        "(docs/conditions.md); `gearcm detect train/evaluate --condition` overrides it; empty: no baseline",
        json_schema_extra=ADDED_LATER,
    )

    @field_validator("condition")
    @classmethod
    def _condition_labels(cls, value: list[str]) -> list[str]:
        names = [v.strip().removeprefix("label.") for v in value]
        bad = [v for v in names if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", v)]
        if bad:
            raise ValueError(f"{bad[0]!r} is not a label name (letters, digits and '_', e.g. 'load_percent')")
        if len(set(names)) != len(names):
            raise ValueError("a condition is listed twice")
        return names

    @field_validator("detectors")
    @classmethod
    def _known_detectors(cls, value: list[str]) -> list[str]:
        from gearcm.detect.detectors import DETECTORS

        if not value:
            raise ValueError("give at least one detector")
        unknown = [v for v in value if v not in DETECTORS]
        if unknown:
            raise ValueError(f"unknown detector(s) {unknown}; expected some of {sorted(DETECTORS)}")
        if len(set(value)) != len(value):
            raise ValueError("detectors are listed twice")
        return value

    @field_validator("feature_sets")
    @classmethod
    def _known_sets(cls, value: list[str]) -> list[str]:
        from gearcm.detect.features import feature_set_parts

        if not value:
            raise ValueError("give at least one feature set")
        for item in value:
            feature_set_parts(item)  # ValueError: names the part at fault (channels are checked against the table)
        return value

    @field_validator("protocols")
    @classmethod
    def _known_protocols(cls, value: list[str]) -> list[str]:
        from gearcm.detect.evaluation import check_protocol

        if not value:
            raise ValueError("give at least one protocol")
        for item in value:
            check_protocol(item)  # ValueError: names it and the accepted forms (labels are checked against the table)
        return value


class RecordingsSection(_Section):
    """``[recordings]``: real recordings instead of a simulation (docs/import.md). With it,
    ``gearcm run`` and ``gearcm evaluate`` start with an import stage (``gearcm import``)
    in place of simulate. index: the index CSV, relative to the config file; the other
    fields are the options of ``gearcm import``."""

    index: str = Field(min_length=1)
    file_format: Literal["csv", "wav", "mat", "mcap"] | None = None
    column: str | list[str] | None = Field(None, description="a list: one channel per column")
    time_column: str | None = None
    sample_rate: float | None = Field(None, gt=0, description="Hz")
    channel: int | list[int] | None = Field(None, description="a list: one channel each (indices checked >= 0)")
    variable: str | None = None
    topic: str | None = None
    axis: Literal["x", "y", "z"] | None = None
    element: int | None = Field(None, ge=0)
    units: str = "m/s^2"
    scale: float = 1.0
    tacho_column: str | None = Field(None, json_schema_extra=ADDED_LATER)
    tacho_channel: int | None = Field(None, ge=0, json_schema_extra=ADDED_LATER)
    pulses_per_revolution: int = Field(1, ge=1, json_schema_extra=ADDED_LATER)

    @model_validator(mode="after")
    def _import_options_valid(self):
        """The checks of ``gearcm import`` (formats.recordings.import_option_problems), each
        as an error naming its recordings.<field>."""
        _raise_field_problems(self, import_option_problems(**self.model_dump(include=set(OPTION_FLAGS))))
        return self


class Config(_Section):
    run: RunSection = RunSection()
    recordings: RecordingsSection | None = None
    simulate: SimulateSection = SimulateSection()
    features: FeaturesSection = FeaturesSection()
    detect: DetectSection = DetectSection()
    dynamics: DynamicsSection = DynamicsSection()

    def impact_train(self, **overrides) -> ImpactTrain:
        """The impact-meshing train of ``[simulate.impact]`` (with ``[dynamics]``'s
        restitution, when set), as a simulate.impact.ImpactTrain."""
        if self.simulate.impact is None:
            raise ConfigError("simulate.impact: this config has no [simulate.impact] table (model = 'impact')")
        if self.dynamics.restitution is not None:
            overrides.setdefault("restitution", self.dynamics.restitution)
        return self.simulate.impact.train(**overrides)
