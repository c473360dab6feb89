"""Turbulent hub-height wind and the high-speed-shaft torque it produces on a 5-MW turbine.

A FAST-like substitute for the turbulent-torque input of the gear model: FAST/OpenFAST is
not installable here, so this module combines

* the IEC 61400-1 normal turbulence model (NTM) with the Kaimal spectrum
  (:func:`turbulence_sigma`, :func:`kaimal_spectrum`, :func:`kaimal_wind_speed`),
* an analytic power-coefficient surface Cp(lambda, beta) calibrated to the NREL 5-MW rotor
  (:class:`PowerCoefficientModel`, :func:`power_coefficient`),
* a quasi-steady aerodynamic rotor on a one-mass drivetrain with the NREL 5-MW baseline
  generator-torque law and gain-scheduled PI pitch controller (:class:`NREL5MW`,
  :func:`rotor_torque`),

into :func:`turbulent_hss_torque`, the torque series the gear model takes as its load.

All quantities are SI unless a field name says otherwise (``*_rpm``, ``*_deg``). Angles of
blade pitch are in degrees in the public interface, as in turbine data sheets. Pure library:
numpy/scipy, and numba for the scalar controller and time-stepping kernels (shared with
:mod:`gearcm.simulate.drivetrain`), no file I/O, no global mutable state.

References
----------
* IEC 61400-1 (ed. 3), Wind turbines - Design requirements: NTM (sect. 6.3.1.3) and the
  Kaimal spectrum of Annex B.
* J. Jonkman, S. Butterfield, W. Musial, G. Scott, "Definition of a 5-MW Reference Wind
  Turbine for Offshore System Development", NREL/TP-500-38060, 2009 (turbine data, the
  baseline torque and pitch controllers, DISCON constants).
* S. Heier, "Grid Integration of Wind Energy Conversion Systems", Wiley, 1998 (the
  exponential Cp(lambda, beta) form); J.G. Slootweg et al., IEEE Trans. Power Syst. 18(1),
  2003 (its use in dynamic turbine models).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType

import numpy as np
from numba import njit
from scipy.optimize import brentq

from gearcm.checks import positive

__all__ = [
    "TURBULENCE_REFERENCE_INTENSITY",
    "turbulence_sigma",
    "kaimal_length_scale",
    "kaimal_spectrum",
    "kaimal_wind_speed",
    "PowerCoefficientModel",
    "power_coefficient",
    "NREL5MW",
    "TorqueSeries",
    "SteadyOperatingPoint",
    "steady_operating_point",
    "rotor_torque",
    "turbulent_hss_torque",
    "turbine_wind_speed",
]

_RPM_TO_RAD_S = math.pi / 30.0
_DEG_TO_RAD = math.pi / 180.0

# IEC 61400-1 ed. 3 reference turbulence intensities I_ref (at 15 m/s); "A+" is ed. 4.
# Read-only mapping: the module holds no mutable state.
TURBULENCE_REFERENCE_INTENSITY = MappingProxyType({"A+": 0.18, "A": 0.16, "B": 0.14, "C": 0.12})


# --------------------------------------------------------------------------------------------
# Turbulence: IEC 61400-1 NTM and the Kaimal spectrum
# --------------------------------------------------------------------------------------------


def turbulence_sigma(mean_speed: float, turbulence_class: str) -> float:
    """Longitudinal turbulence standard deviation of the IEC 61400-1 normal turbulence model.

    sigma_1 = I_ref * (0.75 * V_hub + 5.6)            [m/s]     (IEC 61400-1, 6.3.1.3)

    Parameters
    ----------
    mean_speed : float
        10-minute mean hub-height wind speed V_hub [m/s], > 0.
    turbulence_class : str
        "A+", "A", "B" or "C" (case-insensitive): I_ref = 0.18 / 0.16 / 0.14 / 0.12.

    Returns
    -------
    float
        sigma_1 [m/s] (the 90 % quantile the standard prescribes for design loads).

    Raises
    ------
    ValueError
        If ``mean_speed`` is not positive or ``turbulence_class`` is not a known class.
    """
    mean_speed = positive("mean_speed", mean_speed)
    key = str(turbulence_class).strip().upper()
    if key not in TURBULENCE_REFERENCE_INTENSITY:
        known = ", ".join(repr(k) for k in TURBULENCE_REFERENCE_INTENSITY)
        raise ValueError(f"turbulence_class must be one of {known}, got {turbulence_class!r}")
    return TURBULENCE_REFERENCE_INTENSITY[key] * (0.75 * mean_speed + 5.6)


def kaimal_length_scale(hub_height: float) -> float:
    """Kaimal integral length scale of the longitudinal component, L_1 = 8.1 * Lambda_1 [m].

    Lambda_1 = 0.7 * min(z_hub, 60 m) is the IEC turbulence scale parameter
    (IEC 61400-1, 6.3 and Annex B), so L_1 = 340.2 m for any hub at or above 60 m.
    """
    hub_height = positive("hub_height", hub_height)
    return 8.1 * 0.7 * min(hub_height, 60.0)


def kaimal_spectrum(
    frequency: np.ndarray | float, mean_speed: float, sigma: float, hub_height: float = 90.0
) -> np.ndarray:
    """One-sided Kaimal spectrum of the longitudinal wind speed (IEC 61400-1, Annex B).

    S_1(f) = 4 sigma^2 (L_1 / V) / (1 + 6 f L_1 / V)^(5/3)        [(m/s)^2 / Hz]

    Its integral over 0 <= f < inf is sigma^2.

    Parameters
    ----------
    frequency : array_like, shape (...)
        Frequencies f >= 0 [Hz].
    mean_speed : float
        Hub-height mean wind speed V [m/s].
    sigma : float
        Standard deviation of the longitudinal component [m/s].
    hub_height : float
        Hub height z_hub [m]; sets L_1 via :func:`kaimal_length_scale`.

    Returns
    -------
    np.ndarray, same shape as ``frequency``
        Power spectral density [(m/s)^2/Hz].
    """
    mean_speed = positive("mean_speed", mean_speed)
    if not math.isfinite(sigma) or sigma < 0.0:
        raise ValueError(f"sigma must be a non-negative finite number, got {sigma!r}")
    f = np.asarray(frequency, dtype=float)
    time_scale = kaimal_length_scale(hub_height) / mean_speed  # L_1 / V [s]
    return 4.0 * sigma**2 * time_scale / (1.0 + 6.0 * f * time_scale) ** (5.0 / 3.0)


def kaimal_wind_speed(
    mean_speed: float,
    turbulence_class: str,
    duration: float,
    time_step: float,
    seed: int | None,
    hub_height: float = 90.0,
    *,
    minimum_speed: float = 0.1,
) -> np.ndarray:
    """Hub-height longitudinal wind speed with IEC NTM intensity and a Kaimal spectrum.

    Spectral (random-phase) synthesis, as in TurbSim/Veers for a single point: with
    n = round(duration / time_step) + 1 samples, frequency resolution df = 1 / (n dt) and
    lines f_k = k df (k = 1 .. ceil(n/2) - 1),

        u(t_j) = sum_k sqrt(2 S_1(f_k) df) cos(2 pi f_k t_j + phi_k),  phi_k ~ U[0, 2 pi),

    evaluated with an inverse real FFT, and V(t) = V_hub + u(t). The phases come from
    ``np.random.default_rng(seed)``, so a given seed always gives the same series.

    Variance: the amplitudes are deterministic, so the sample variance of u equals the
    discrete spectrum sum  sum_k S_1(f_k) df  exactly (Parseval). That sum approximates
    sigma_1^2 = integral of S_1 but misses the content below ~df/2 (the record is finite) and
    above the Nyquist frequency 1/(2 dt); e.g. at V = 10 m/s about 10 % of the variance lies
    below 1/1200 Hz, so a 600-s record has a standard deviation near 0.95 sigma_1 and a
    3600-s record near 0.99 sigma_1. The series is deliberately *not* rescaled to sigma_1:
    that would put the missing low-frequency energy into the resolved band. The DC line is
    zero (the sample mean is exactly V_hub before clipping) and so is the Nyquist line when n
    is even. The synthesised series is periodic with period n dt.

    Parameters
    ----------
    mean_speed : float
        Hub-height mean wind speed V_hub [m/s], > 0.
    turbulence_class : str
        IEC class "A+", "A", "B" or "C" (see :func:`turbulence_sigma`).
    duration : float
        Record length [s], >= time_step.
    time_step : float
        Sampling interval dt [s], > 0.
    seed : int or None
        Seed for ``np.random.default_rng``; ``None`` draws fresh OS entropy (not reproducible).
    hub_height : float
        Hub height [m] (default 90 m, the NREL 5-MW hub).
    minimum_speed : float
        Floor [m/s] the series is clipped to (keyword only, default 0.1 m/s), so that tip-speed
        ratios stay finite; it is reached only for very low mean speeds and high turbulence.

    Returns
    -------
    np.ndarray, shape (n,)
        Wind speed [m/s] at t = 0, dt, ..., (n - 1) dt.
    """
    mean_speed = positive("mean_speed", mean_speed)
    sigma = turbulence_sigma(mean_speed, turbulence_class)
    duration = positive("duration", duration)
    time_step = positive("time_step", time_step)
    hub_height = positive("hub_height", hub_height)
    if duration < time_step:
        raise ValueError(f"duration ({duration} s) must be at least time_step ({time_step} s)")
    if not math.isfinite(minimum_speed) or minimum_speed < 0.0:
        raise ValueError(f"minimum_speed must be non-negative, got {minimum_speed!r}")

    n_samples = int(round(duration / time_step)) + 1
    frequency = np.fft.rfftfreq(n_samples, d=time_step)  # shape (n//2 + 1,)
    resolution = 1.0 / (n_samples * time_step)
    psd = kaimal_spectrum(frequency, mean_speed, sigma, hub_height)

    rng = np.random.default_rng(seed)
    phases = rng.uniform(0.0, 2.0 * math.pi, size=frequency.size)
    # numpy's irfft is x_j = (1/n) sum over the full Hermitian spectrum, so a line of complex
    # amplitude X_k contributes (2/n)|X_k| cos(...): |X_k| = (n/2) sqrt(2 S df).
    amplitude = 0.5 * n_samples * np.sqrt(2.0 * psd * resolution)
    amplitude[0] = 0.0
    if n_samples % 2 == 0:
        amplitude[-1] = 0.0
    spectrum = amplitude * np.exp(1j * phases)
    fluctuation = np.fft.irfft(spectrum, n=n_samples)
    return np.maximum(mean_speed + fluctuation, minimum_speed)


# --------------------------------------------------------------------------------------------
# Aerodynamics: analytic power-coefficient surface
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PowerCoefficientModel:
    """Coefficients of a Heier-type exponential power-coefficient surface.

        1/lambda_i = 1/lambda - c7
        Cp(lambda, beta) = max(0, c1 (c2/lambda_i - c3 beta^2 - c4) exp(-c5/lambda_i) + c6 lambda)

    with lambda = Omega R / V the tip-speed ratio and beta the collective pitch [deg].
    Heier's generic surface is c1 (c2/lambda_i - c3 beta - c4) exp(-c5/lambda_i) + c6 lambda
    with 1/lambda_i = 1/(lambda + 0.08 beta) - 0.035/(beta^3 + 1) and c1..c6 = 0.5176, 116,
    0.4, 5, 21, 0.0068. Here the pitch coupling inside lambda_i is dropped (c7 plays the
    role of 0.035) and the linear pitch penalty becomes c3 beta^2, so that
    dCp/dbeta = -2 c1 c3 beta exp(-c5/lambda_i) <= 0: Cp is non-increasing in beta at every
    lambda by construction (Heier's original rises with pitch at low lambda).

    The defaults were fitted by weighted least squares to the NREL 5-MW rotor performance
    table distributed with NREL's ROSCO toolbox (Test_Cases/NREL-5MW/Cp_Ct_Cq.NREL5MW.txt,
    a CCBlade BEM map), over lambda = 3 .. 11 and beta = 0 .. 24.5 deg (points with Cp > -0.02),
    with beta = 0 weighted 3x and the optimum pinned near lambda = 7.7. Result (checked in
    tests/test_wind.py): Cp_max = 0.470 at lambda = 7.95, beta = 0 (the report quotes 0.482 at
    7.55, the ROSCO map 0.466 near 7.5-8); rms error 0.017 over the fitted map. The largest
    errors are -0.05..-0.07 at lambda = 10-11 with 2-5 deg of pitch (where the real rotor
    gains a little Cp from pitch, which a surface monotone in beta cannot follow) and
    +0.03..+0.05 on the stalled side lambda < 4.5 at beta = 0; the controlled turbine visits
    neither in steady operation. At rated rotor speed the surface reaches rated power at
    11.48 m/s (report: 11.4) and needs 4.2 / 10.6 / 14.6 / 19.7 / 24.1 deg of pitch at
    12 / 15 / 18 / 22 / 25 m/s (ROSCO map: 3.6 / 10.4 / 14.8 / 19.6 / 22.8 deg), with a pitch
    sensitivity dP/dbeta of -17 / -48 / -63 / -70 / -70 MW/rad (ROSCO map: -18 / -46 / -65 /
    -88 / -104); the NREL PI gains are used unchanged and stay well damped on this surface.
    """

    c1: float = 0.2571
    c2: float = 97.12
    c3: float = 0.07342  # 1/deg^2
    c4: float = 5.595
    c5: float = 15.8
    c6: float = 0.03238
    c7: float = 0.02885


def power_coefficient(
    tip_speed_ratio: np.ndarray | float,
    pitch_deg: np.ndarray | float,
    *,
    model: PowerCoefficientModel = PowerCoefficientModel(),
) -> np.ndarray:
    """Rotor power coefficient Cp(lambda, beta) of the surface :class:`PowerCoefficientModel`.

    Parameters
    ----------
    tip_speed_ratio : array_like
        lambda = Omega R / V [-]; values <= 0 give Cp = 0.
    pitch_deg : array_like, broadcastable against ``tip_speed_ratio``
        Collective blade pitch beta [deg], >= 0 (feathering direction).
    model : PowerCoefficientModel
        Surface coefficients (keyword only; default: calibrated to the NREL 5-MW rotor).

    Returns
    -------
    np.ndarray, broadcast shape of the inputs
        Cp >= 0 [-] (clipped at zero: the model gives no braking torque).
    """
    lam = np.asarray(tip_speed_ratio, dtype=float)
    beta = np.asarray(pitch_deg, dtype=float)
    positive = lam > 0.0
    safe_lam = np.where(positive, lam, 1.0)
    inv_lambda_i = 1.0 / safe_lam - model.c7
    cp = (
        model.c1 * (model.c2 * inv_lambda_i - model.c3 * beta**2 - model.c4) * np.exp(-model.c5 * inv_lambda_i)
        + model.c6 * lam
    )
    return np.where(positive, np.maximum(cp, 0.0), 0.0)


def _cp_coefficients(m: PowerCoefficientModel) -> np.ndarray:
    """(c1, ..., c7) of ``m`` as a float array, shape (7,), the form the compiled kernels take."""
    return np.array([m.c1, m.c2, m.c3, m.c4, m.c5, m.c6, m.c7], dtype=float)


@njit(cache=True)
def _cp_kernel(lam: float, beta: float, c: np.ndarray) -> float:
    """Scalar twin of :func:`power_coefficient`; ``c`` = (c1, ..., c7) from :func:`_cp_coefficients`."""
    if lam <= 0.0:
        return 0.0
    inv_lambda_i = 1.0 / lam - c[6]
    cp = c[0] * (c[1] * inv_lambda_i - c[2] * beta * beta - c[3]) * math.exp(-c[4] * inv_lambda_i) + c[5] * lam
    return cp if cp > 0.0 else 0.0


# --------------------------------------------------------------------------------------------
# Turbine data
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NREL5MW:
    """NREL 5-MW reference turbine (Jonkman et al. 2009, NREL/TP-500-38060), controller included.

    Speeds carry their unit in the name; LSS = low-speed (rotor) shaft, HSS = high-speed
    (generator) shaft. Controller constants follow the report's baseline DISCON controller
    (chapter 7 and its DISCON source listing): a variable-speed generator-torque law with
    regions 1, 1 1/2, 2, 2 1/2 and 3, and a gain-scheduled PI collective-pitch controller on
    the HSS speed error. Simplifications: no generator-speed low-pass filter, an ideal pitch
    actuator with a rate limit, and no supervisory start-up/shut-down logic (cut-in and
    cut-out wind speeds are data only).
    """

    # Rotor and nacelle
    rotor_radius: float = 63.0  # m
    hub_height: float = 90.0  # m
    air_density: float = 1.225  # kg/m^3
    gearbox_ratio: float = 97.0  # -
    rotor_inertia: float = 3.868e7  # kg m^2, about the LSS
    generator_inertia: float = 534.116  # kg m^2, about the HSS
    # Operating envelope
    cut_in_wind_speed: float = 3.0  # m/s
    rated_wind_speed: float = 11.4  # m/s (data sheet; the model reaches rated at 11.48 m/s)
    cut_out_wind_speed: float = 25.0  # m/s
    cut_in_rotor_speed_rpm: float = 6.9
    rated_rotor_speed_rpm: float = 12.1
    rated_generator_speed_rpm: float = 1173.7  # HSS; also the pitch-controller set point
    rated_generator_torque: float = 43093.55  # N m, HSS
    generator_efficiency: float = 0.944  # -
    optimal_tip_speed_ratio: float = 7.55  # - (data sheet; K below sets the operating lambda)
    # Generator-torque controller (HSS)
    # K = 0.5 rho pi R^5 Cp_max / (lambda_opt^3 N^3) with the report's Cp_max = 0.482 at 7.55;
    # on the fitted Cp surface it holds the rotor at lambda ~ 7.5 in region 2.
    region2_torque_constant: float = 0.0255764  # N m / rpm^2, T = K * n_gen^2
    region2_start_generator_speed_rpm: float = 871.0  # end of the region 1 1/2 ramp
    region3_start_generator_speed_rpm: float = 1161.963  # 99 % of rated (DISCON VS_RtGnSp)
    region3_minimum_pitch_deg: float = 1.0  # at or above this pitch: region 3 torque
    region2_5_slip_percent: float = 10.0  # induction-machine-like slope in region 2 1/2
    maximum_generator_torque: float = 47402.91  # N m (10 % above rated)
    generator_torque_rate_limit: float = 15000.0  # N m / s
    # Pitch controller: theta = GK (Kp e + Ki int e dt), e = HSS speed error [rad/s],
    # GK = 1 / (1 + theta / theta_K)
    pitch_proportional_gain: float = 0.01882681  # s (rad of pitch per rad/s of HSS error)
    pitch_integral_gain: float = 0.008068634  # - (rad of pitch per rad of integrated error)
    pitch_gain_schedule_deg: float = 6.302336  # theta_K: pitch where dP/dtheta has doubled
    pitch_rate_limit_deg_s: float = 8.0
    minimum_pitch_deg: float = 0.0
    maximum_pitch_deg: float = 90.0
    # Aerodynamics
    power_coefficient_model: PowerCoefficientModel = field(default_factory=PowerCoefficientModel)

    def __post_init__(self) -> None:
        for name in (
            "rotor_radius",
            "hub_height",
            "air_density",
            "gearbox_ratio",
            "rotor_inertia",
            "generator_inertia",
            "rated_generator_speed_rpm",
            "rated_generator_torque",
            "generator_efficiency",
            "pitch_proportional_gain",
            "pitch_integral_gain",
            "pitch_gain_schedule_deg",
            "pitch_rate_limit_deg_s",
        ):
            positive(name, getattr(self, name))
        cut_in = self.cut_in_rotor_speed_rpm * self.gearbox_ratio
        if not (
            0.0
            <= cut_in
            < self.region2_start_generator_speed_rpm
            < self.region3_start_generator_speed_rpm
            <= self.rated_generator_speed_rpm
        ):
            raise ValueError(
                "generator-speed thresholds must satisfy cut-in < region-2 start < region-3 start <= rated"
            )
        if not 0.0 <= self.minimum_pitch_deg < self.maximum_pitch_deg:
            raise ValueError("pitch range must satisfy 0 <= minimum_pitch_deg < maximum_pitch_deg")
        if self.maximum_generator_torque < self.rated_generator_torque:
            raise ValueError("maximum_generator_torque must not be below rated_generator_torque")

    @property
    def rotor_area(self) -> float:
        """Swept area pi R^2 [m^2]."""
        return math.pi * self.rotor_radius**2

    @property
    def rated_generator_speed(self) -> float:
        """Rated HSS speed [rad/s] (122.91 rad/s for 1173.7 rpm)."""
        return self.rated_generator_speed_rpm * _RPM_TO_RAD_S

    @property
    def rated_mechanical_power(self) -> float:
        """Rated generator shaft power T_rated * Omega_gen,rated [W] (5.297 MW)."""
        return self.rated_generator_torque * self.rated_generator_speed

    @property
    def rated_electrical_power(self) -> float:
        """Rated electrical power eta * P_mech,rated [W] (5.0 MW)."""
        return self.generator_efficiency * self.rated_mechanical_power

    @property
    def drivetrain_inertia(self) -> float:
        """One-mass drivetrain inertia about the LSS, J = J_rotor + N^2 J_gen [kg m^2]."""
        return self.rotor_inertia + self.gearbox_ratio**2 * self.generator_inertia


# --------------------------------------------------------------------------------------------
# Controller laws (scalar, SI, HSS quantities)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _TorqueLaw:
    """Precomputed constants of the DISCON variable-speed torque law (HSS, rad/s and N m)."""

    cut_in: float
    region2_start: float
    region3_start: float
    k: float  # N m / (rad/s)^2
    slope15: float
    slope25: float
    sync_speed: float
    transition: float  # start of region 2 1/2
    rated_power: float
    max_torque: float
    region3_min_pitch: float  # deg

    @classmethod
    def of(cls, t: NREL5MW) -> _TorqueLaw:
        cut_in = t.cut_in_rotor_speed_rpm * t.gearbox_ratio * _RPM_TO_RAD_S
        region2_start = t.region2_start_generator_speed_rpm * _RPM_TO_RAD_S
        region3_start = t.region3_start_generator_speed_rpm * _RPM_TO_RAD_S
        k = t.region2_torque_constant / _RPM_TO_RAD_S**2
        rated_power = t.rated_mechanical_power
        sync_speed = region3_start / (1.0 + 0.01 * t.region2_5_slip_percent)
        slope15 = k * region2_start**2 / (region2_start - cut_in)
        slope25 = (rated_power / region3_start) / (region3_start - sync_speed)
        disc = slope25 * (slope25 - 4.0 * k * sync_speed)
        if k == 0.0:
            transition = sync_speed
        elif disc < 0.0:
            raise ValueError("region 2 1/2 slope does not intersect the region-2 curve")
        else:
            transition = (slope25 - math.sqrt(disc)) / (2.0 * k)
        return cls(
            cut_in,
            region2_start,
            region3_start,
            k,
            slope15,
            slope25,
            sync_speed,
            transition,
            rated_power,
            t.maximum_generator_torque,
            t.region3_minimum_pitch_deg,
        )

    @cached_property
    def constants(self) -> np.ndarray:
        """The fields in declaration order as a read-only float array, shape (11,), for the kernels."""
        values = np.array(
            [
                self.cut_in,
                self.region2_start,
                self.region3_start,
                self.k,
                self.slope15,
                self.slope25,
                self.sync_speed,
                self.transition,
                self.rated_power,
                self.max_torque,
                self.region3_min_pitch,
            ],
            dtype=float,
        )
        values.setflags(write=False)
        return values

    def command(self, generator_speed: float, pitch_deg: float) -> float:
        """Generator torque command [N m] for HSS speed [rad/s] and current pitch [deg]."""
        return _torque_command(float(generator_speed), float(pitch_deg), self.constants)


@njit(cache=True)
def _torque_command(w: float, pitch_deg: float, law: np.ndarray) -> float:
    """The DISCON torque law: generator torque [N m] at HSS speed ``w`` [rad/s] and pitch [deg].

    ``law`` is :attr:`_TorqueLaw.constants` (cut_in, region2_start, region3_start, k, slope15,
    slope25, sync_speed, transition, rated_power, max_torque, region3_min_pitch). The one
    implementation of the law: :meth:`_TorqueLaw.command`, :func:`rotor_torque` and the
    two-mass drivetrain all call it.
    """
    cut_in, region2_start, region3_start, k = law[0], law[1], law[2], law[3]
    slope15, slope25, sync_speed, transition = law[4], law[5], law[6], law[7]
    rated_power, max_torque, region3_min_pitch = law[8], law[9], law[10]
    if w >= region3_start or pitch_deg >= region3_min_pitch:
        torque = rated_power / w if w > 0.0 else max_torque
    elif w <= cut_in:
        torque = 0.0
    elif w < region2_start:
        torque = slope15 * (w - cut_in)
    elif w < transition:
        torque = k * w * w
    else:
        torque = slope25 * (w - sync_speed)
    return min(torque, max_torque)


def _pitch_constants(t: NREL5MW) -> np.ndarray:
    """Pitch-controller constants for :func:`_pitch_step`, shape (7,).

    HSS speed set point [rad/s], Kp [s], Ki [-], theta_K [rad], minimum and maximum pitch
    [rad], pitch rate limit [rad/s].
    """
    return np.array(
        [
            t.rated_generator_speed,
            t.pitch_proportional_gain,
            t.pitch_integral_gain,
            t.pitch_gain_schedule_deg * _DEG_TO_RAD,
            t.minimum_pitch_deg * _DEG_TO_RAD,
            t.maximum_pitch_deg * _DEG_TO_RAD,
            t.pitch_rate_limit_deg_s * _DEG_TO_RAD,
        ],
        dtype=float,
    )


def _pitch_integral(pitch: float, t: NREL5MW) -> float:
    """PI integrator state [rad of HSS angle] that reproduces ``pitch`` [rad] at zero speed error."""
    return pitch / (t.pitch_integral_gain / (1.0 + pitch / (t.pitch_gain_schedule_deg * _DEG_TO_RAD)))


@njit(cache=True)
def _pitch_step(pitch: float, integral: float, generator_speed: float, dt: float, c: np.ndarray) -> tuple[float, float]:
    """One step ``dt`` [s] of the DISCON gain-scheduled PI pitch controller.

    ``pitch`` [rad] and ``integral`` [rad of HSS angle] are the controller state, ``c`` is
    :func:`_pitch_constants`. The gain is scheduled on the previous pitch, as in DISCON; the
    integrator is clamped so that the integral term alone stays within the pitch limits
    (anti-windup) and the pitch moves at most rate * dt. Returns the new (pitch, integral).
    """
    reference, kp, ki, theta_k = c[0], c[1], c[2], c[3]
    pitch_min, pitch_max, pitch_step = c[4], c[5], c[6] * dt
    gain = 1.0 / (1.0 + pitch / theta_k)
    error = generator_speed - reference
    integral += error * dt
    integral = min(max(integral, pitch_min / (gain * ki)), pitch_max / (gain * ki))
    command = gain * (kp * error + ki * integral)
    command = min(max(command, pitch_min), pitch_max)
    pitch += min(max(command - pitch, -pitch_step), pitch_step)
    return pitch, integral


@njit(cache=True)
def _rate_limited(value: float, target: float, max_step: float) -> float:
    """``value`` moved towards ``target`` by at most ``max_step`` (the torque rate limiter)."""
    return value + min(max(target - value, -max_step), max_step)


@njit(cache=True)
def _aero_torque_kernel(
    v: float, omega: float, pitch_deg: float, half_rho_area: float, radius: float, cp: np.ndarray
) -> float:
    """Aerodynamic LSS torque [N m] 0.5 rho A V^3 Cp(Omega R / V, beta) / Omega, V > 0.

    At standstill it is the limit of V^3 Cp / Omega as Omega -> 0 (Cp -> c6 lambda).
    ``cp`` is :func:`_cp_coefficients` of the turbine's surface.
    """
    if omega > 0.0:
        return half_rho_area * v * v * v * _cp_kernel(omega * radius / v, pitch_deg, cp) / omega
    return half_rho_area * v * v * radius * max(cp[5], 0.0)


def _aero_torque(t: NREL5MW, wind_speed: float, rotor_speed: float, pitch_deg: float) -> float:
    """Quasi-steady aerodynamic LSS torque 0.5 rho pi R^2 V^3 Cp(lambda, beta) / Omega [N m]
    (:func:`_aero_torque_kernel`; 0 without wind)."""
    if wind_speed <= 0.0:
        return 0.0
    return _aero_torque_kernel(
        float(wind_speed),
        float(rotor_speed),
        float(pitch_deg),
        0.5 * t.air_density * t.rotor_area,
        t.rotor_radius,
        _cp_coefficients(t.power_coefficient_model),
    )


# --------------------------------------------------------------------------------------------
# Steady operating point
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SteadyOperatingPoint:
    """Equilibrium of rotor, torque law and pitch controller in a constant wind.

    Attributes: ``wind_speed`` [m/s], ``rotor_speed`` [rad/s, LSS], ``pitch`` [deg],
    ``generator_torque`` [N m, HSS], ``aero_torque`` [N m, LSS].
    """

    wind_speed: float
    rotor_speed: float
    pitch: float
    generator_torque: float
    aero_torque: float


def steady_operating_point(wind_speed: float, turbine: NREL5MW = NREL5MW()) -> SteadyOperatingPoint:
    """Solve T_aero(Omega, V, beta) = N T_gen(N Omega, beta) for the controlled equilibrium.

    Below rated the pitch is at its minimum and Omega is the stable root (aerodynamic minus
    generator torque changes sign from + to - as Omega increases; the highest such root,
    i.e. not the stalled one). If even at the pitch-controller set point the aerodynamic
    torque exceeds the generator torque, the turbine is in region 3: Omega is the set point
    and the pitch solves T_aero = N P_rated / Omega_gen,rated on [min, max] pitch.

    Parameters
    ----------
    wind_speed : float
        Constant hub-height wind speed [m/s], > 0.
    turbine : NREL5MW
        Turbine and controller data.

    Returns
    -------
    SteadyOperatingPoint
    """
    wind_speed = positive("wind_speed", wind_speed)
    law = _TorqueLaw.of(turbine)
    ratio = turbine.gearbox_ratio
    pitch0 = turbine.minimum_pitch_deg
    reference = turbine.rated_generator_speed / ratio  # rotor-speed set point [rad/s]

    def imbalance(rotor_speed: float, pitch_deg: float) -> float:
        return _aero_torque(turbine, wind_speed, rotor_speed, pitch_deg) - ratio * law.command(
            ratio * rotor_speed, pitch_deg
        )

    if imbalance(reference, pitch0) > 0.0:  # region 3: pitch to feather at rated speed
        target = ratio * law.command(turbine.rated_generator_speed, turbine.maximum_pitch_deg)
        pitch = brentq(
            lambda b: _aero_torque(turbine, wind_speed, reference, b) - target,
            pitch0,
            turbine.maximum_pitch_deg,
            xtol=1e-10,
        )
        rotor_speed = reference
    else:
        grid = np.linspace(reference * 1e-3, reference, 2001)
        values = np.array([imbalance(w, pitch0) for w in grid])
        crossings = np.flatnonzero((values[:-1] > 0.0) & (values[1:] <= 0.0))
        if crossings.size == 0:  # no driving torque at any speed: rotor at rest
            rotor_speed = 0.0
        else:
            i = crossings[-1]
            rotor_speed = brentq(lambda w: imbalance(w, pitch0), grid[i], grid[i + 1], xtol=1e-12)
        pitch = pitch0
    generator_torque = law.command(ratio * rotor_speed, pitch)
    return SteadyOperatingPoint(
        wind_speed=wind_speed,
        rotor_speed=float(rotor_speed),
        pitch=float(pitch),
        generator_torque=float(generator_torque),
        aero_torque=_aero_torque(turbine, wind_speed, rotor_speed, pitch),
    )


# --------------------------------------------------------------------------------------------
# Time simulation
# --------------------------------------------------------------------------------------------


def _readonly(values: np.ndarray) -> np.ndarray:
    array = np.array(values, dtype=float, copy=True)
    array.setflags(write=False)
    return array


def _freeze_series(series: object, names: tuple[str, ...]) -> None:
    """Replace the fields ``names`` of a frozen dataclass of time series by read-only float
    copies, checking that they are 1-D and of one length (ValueError naming the field)."""
    arrays = [_readonly(getattr(series, name)) for name in names]
    n = arrays[0].shape
    for name, array in zip(names, arrays, strict=True):
        if array.ndim != 1 or array.shape != n:
            raise ValueError(f"{type(series).__name__}.{name} must be 1-D with shape {n}, got {array.shape}")
        object.__setattr__(series, name, array)


@dataclass(frozen=True, eq=False)
class TorqueSeries:
    """Time series of the rotor-drivetrain simulation, all shape (n,), read-only arrays.

    Attributes
    ----------
    time : s, starting at 0 with a fixed step
    wind_speed : m/s, hub-height wind driving the rotor
    rotor_speed : rad/s, LSS speed Omega
    pitch : deg, collective blade pitch
    aero_torque : N m, aerodynamic torque on the LSS
    hss_torque : N m, LSS torque transmitted to the gearbox divided by the gearbox ratio,
        (T_aero - J_rotor dOmega/dt) / N; this is the torque the gear model uses. In steady
        operation it equals the generator torque.
    """

    time: np.ndarray
    wind_speed: np.ndarray
    rotor_speed: np.ndarray
    pitch: np.ndarray
    aero_torque: np.ndarray
    hss_torque: np.ndarray

    def __post_init__(self) -> None:
        _freeze_series(self, ("time", "wind_speed", "rotor_speed", "pitch", "aero_torque", "hss_torque"))

    @property
    def aero_power(self) -> np.ndarray:
        """Aerodynamic (rotor shaft) power T_aero * Omega [W], shape (n,)."""
        return self.aero_torque * self.rotor_speed


@njit(cache=True)
def _one_mass_loop(
    wind: np.ndarray,
    dt: float,
    omega: float,
    pitch: float,
    integral: float,
    generator_torque: float,
    ratio: float,
    inertia: float,
    rotor_inertia: float,
    half_rho_area: float,
    radius: float,
    cp: np.ndarray,
    law: np.ndarray,
    pitch_constants: np.ndarray,
    torque_step: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Explicit-Euler loop of :func:`rotor_torque`: rotor speed, pitch [deg], aero and HSS torque."""
    n = wind.size
    out_omega = np.empty(n)
    out_pitch = np.empty(n)
    out_aero = np.empty(n)
    out_hss = np.empty(n)
    for j in range(n):
        v = wind[j]
        generator_speed = ratio * omega
        pitch, integral = _pitch_step(pitch, integral, generator_speed, dt, pitch_constants)
        pitch_deg = pitch / _DEG_TO_RAD
        generator_torque = _rate_limited(
            generator_torque, _torque_command(generator_speed, pitch_deg, law), torque_step
        )
        aero = _aero_torque_kernel(v, omega, pitch_deg, half_rho_area, radius, cp)
        acceleration = (aero - ratio * generator_torque) / inertia
        out_omega[j] = omega
        out_pitch[j] = pitch_deg
        out_aero[j] = aero
        out_hss[j] = (aero - rotor_inertia * acceleration) / ratio
        omega = max(omega + dt * acceleration, 0.0)
    return out_omega, out_pitch, out_aero, out_hss


def rotor_torque(
    wind_speed: np.ndarray,
    time_step: float,
    turbine: NREL5MW = NREL5MW(),
    initial_rotor_speed: float | None = None,
) -> TorqueSeries:
    """Simulate rotor speed, pitch and gearbox input torque for a hub-height wind series.

    Model (one-mass drivetrain referred to the LSS, quasi-steady aerodynamics):

        T_aero = 0.5 rho pi R^2 V^3 Cp(Omega R / V, beta) / Omega
        J dOmega/dt = T_aero - N T_gen,      J = J_rotor + N^2 J_gen
        T_hss = (T_aero - J_rotor dOmega/dt) / N

    T_gen follows the NREL 5-MW baseline torque law on the HSS speed Omega_gen = N Omega:
    0 below cut-in, a linear ramp (region 1 1/2), K Omega_gen^2 (region 2), a linear
    slip-type transition (region 2 1/2) and constant power P_rated / Omega_gen in region 3
    (also whenever the pitch is at or above 1 deg), capped at the maximum torque and
    rate-limited (15 kN m/s). The pitch is the DISCON gain-scheduled PI law on the HSS speed
    error with integrator anti-windup at the pitch limits and an 8 deg/s rate limit.
    Integration: explicit Euler with the fixed step of the input (the slowest and fastest
    retained dynamics, aerodynamic damping of ~10 s and the ~0.6 rad/s pitch loop, are far
    slower than steps of 0.01-0.1 s).

    Start: with ``initial_rotor_speed=None`` the simulation starts at the steady operating
    point (:func:`steady_operating_point`) of the first wind sample, with the PI integrator
    and the torque rate limiter initialised to match, so a constant wind gives constant
    outputs. Otherwise the rotor starts at ``initial_rotor_speed`` [rad/s] with the pitch and
    integrator of that steady point (useful to check the controller's recovery).

    Parameters
    ----------
    wind_speed : array_like, shape (n,), n >= 2
        Hub-height wind speed [m/s] sampled every ``time_step``; values must be > 0.
    time_step : float
        Sampling and integration step [s], > 0.
    turbine : NREL5MW
        Turbine, controller and Cp-surface data.
    initial_rotor_speed : float or None
        Initial LSS speed [rad/s], >= 0, or None for the steady operating point.

    Returns
    -------
    TorqueSeries
        Arrays of shape (n,). Per sample j: rotor speed and pitch at t_j and the torques at
        t_j; dOmega/dt is the Euler slope from t_j to t_{j+1}.
    """
    wind = np.asarray(wind_speed, dtype=float)
    if wind.ndim != 1 or wind.size < 2:
        raise ValueError(f"wind_speed must be a 1-D array of at least 2 samples, got shape {wind.shape}")
    if not np.all(np.isfinite(wind)) or np.any(wind <= 0.0):
        raise ValueError("wind_speed must contain only positive finite values")
    dt = positive("time_step", time_step)

    law = _TorqueLaw.of(turbine)
    ratio = turbine.gearbox_ratio
    steady = steady_operating_point(float(wind[0]), turbine)
    if initial_rotor_speed is None:
        omega = steady.rotor_speed
    else:
        omega = float(initial_rotor_speed)
        if not math.isfinite(omega) or omega < 0.0:
            raise ValueError(f"initial_rotor_speed must be >= 0 rad/s, got {initial_rotor_speed!r}")
    pitch = steady.pitch * _DEG_TO_RAD  # rad
    integral = _pitch_integral(pitch, turbine)
    generator_torque = law.command(ratio * omega, steady.pitch)

    n = wind.size
    out_omega, out_pitch, out_aero, out_hss = _one_mass_loop(
        wind,
        dt,
        omega,
        pitch,
        integral,
        generator_torque,
        ratio,
        turbine.drivetrain_inertia,
        turbine.rotor_inertia,
        0.5 * turbine.air_density * turbine.rotor_area,
        turbine.rotor_radius,
        _cp_coefficients(turbine.power_coefficient_model),
        law.constants,
        _pitch_constants(turbine),
        turbine.generator_torque_rate_limit * dt,
    )

    return TorqueSeries(
        time=np.arange(n) * dt,
        wind_speed=wind,
        rotor_speed=out_omega,
        pitch=out_pitch,
        aero_torque=out_aero,
        hss_torque=out_hss,
    )


def turbulent_hss_torque(
    mean_speed: float,
    turbulence_class: str,
    duration: float,
    time_step: float,
    seed: int | None,
    turbine: NREL5MW = NREL5MW(),
) -> TorqueSeries:
    """Gearbox input torque of the turbine in IEC NTM / Kaimal turbulence (physical time base).

    Composes :func:`kaimal_wind_speed` (at ``turbine.hub_height``) and :func:`rotor_torque`
    (started at the steady operating point of the first wind sample). Wind and torque share
    the time base: n = round(duration / time_step) + 1 samples at t = 0, dt, ...; no
    stretching is applied (this is the "physically timed" mode of the research notes).

    Parameters
    ----------
    mean_speed : float
        Hub-height mean wind speed [m/s], within [cut-in, cut-out] of ``turbine``.
    turbulence_class : str
        IEC class "A+", "A", "B" or "C".
    duration, time_step : float
        Record length and step [s].
    seed : int or None
        Seed of the wind phases (see :func:`kaimal_wind_speed`).
    turbine : NREL5MW
        Turbine data.

    Returns
    -------
    TorqueSeries
        ``hss_torque`` [N m] is the torque for the gear model.
    """
    wind = turbine_wind_speed(mean_speed, turbulence_class, duration, time_step, seed, turbine)
    return rotor_torque(wind, time_step, turbine)


def turbine_wind_speed(
    mean_speed: float,
    turbulence_class: str,
    duration: float,
    time_step: float,
    seed: int | None,
    turbine: NREL5MW = NREL5MW(),
) -> np.ndarray:
    """IEC NTM / Kaimal hub-height wind (:func:`kaimal_wind_speed` at ``turbine.hub_height``)
    for a mean speed within the turbine's operating range [cut-in, cut-out], m/s; shape
    (round(duration / time_step) + 1,). The wind of :func:`turbulent_hss_torque` and of the
    two-mass drivetrain (:func:`gearcm.simulate.drivetrain.simulate_drivetrain`)."""
    mean_speed = positive("mean_speed", mean_speed)
    if not turbine.cut_in_wind_speed <= mean_speed <= turbine.cut_out_wind_speed:
        raise ValueError(
            f"mean_speed must lie within the operating range [{turbine.cut_in_wind_speed}, "
            f"{turbine.cut_out_wind_speed}] m/s, got {mean_speed}"
        )
    return kaimal_wind_speed(mean_speed, turbulence_class, duration, time_step, seed, hub_height=turbine.hub_height)
