"""Two-mass torsional drivetrain of the NREL 5-MW turbine, driven by the turbulent rotor torque.

The one-mass rotor of :func:`gearcm.simulate.wind.rotor_torque` turns the gearbox at the
rotor speed; here the low-speed shaft (LSS) is a torsional spring and damper between the
rotor and the gearbox, so the generator, and with it the gearbox's high-speed side, runs at a
variable speed of its own: the free-free drivetrain mode (2.2 Hz, 5 % damping for the NREL
5-MW data) rides on the slow rotor-speed changes.

Equations (all angles and speeds positive in the direction of rotation, LSS quantities on
the rotor side, HSS quantities on the generator side, gearbox ideal and rigid with ratio N)::

    J_r  w_r' = T_aero(V, w_r, beta) - T_s
    J_g  w_g' = T_s / N - T_gen
    T_s = K (theta_r - theta_g / N) + C (w_r - w_g / N)          (LSS shaft torque)
    phi' = w_r - w_g / N,  phi = theta_r - theta_g / N            (LSS twist)
    theta_g' = w_g

with J_r the rotor (hub + blades) inertia about the LSS, J_g the generator inertia about the
HSS, K and C the equivalent drive-shaft torsional spring and damper (cast to the LSS),
T_aero the quasi-steady aerodynamic torque of :mod:`gearcm.simulate.wind` and T_gen the
generator torque of the NREL 5-MW baseline torque law with the gain-scheduled PI pitch
controller (both shared with :func:`~gearcm.simulate.wind.rotor_torque`: one implementation,
in :mod:`gearcm.simulate.wind`). The state integrated is (phi, w_r, w_g, theta_g): the twist
phi is its own state, never the difference of two large angles.

Linear analysis (:func:`drivetrain_modes`): with constant external torques the relative
motion is the oscillator J_eq phi'' + C phi' + K phi = (forcing), J_eq = J_r N^2 J_g /
(J_r + N^2 J_g), so w_n^2 = K (1/J_r + 1/(N^2 J_g)) and zeta = C w_n / (2 K).

Integration: classical fourth-order Runge-Kutta on a fixed sub-step h of at most 1 ms and at
most 0.3 / |lambda|max of the torsional mode (so K -> infinity stays stable and accurate),
chosen so that the input and output steps are whole multiples of h. Inputs given at the
input step (wind speed, or prescribed torques) are interpolated linearly in time inside a
step. The controller (pitch PI step, torque law, torque rate limit) runs at every sub-step
(sampled at the start of the sub-step, held over it: zero-order hold), i.e. at ~1 kHz like a
turbine controller, so the result does not depend on the sampling step of the wind.

The numbers of the NREL 5-MW drivetrain (:class:`Drivetrain` defaults): gearbox ratio 97,
generator inertia 534.116 kg m^2 about the HSS, equivalent drive-shaft torsional spring
867,637,000 N m/rad and damper 6,215,000 N m s/rad (J. Jonkman, S. Butterfield, W. Musial,
G. Scott, NREL/TP-500-38060, 2009, Table 5-1 "Drivetrain properties"; the same values are the
ElastoDyn inputs GBRatio, GenIner, DTTorSpr and DTTorDmp of NREL's model in the OpenFAST
regression tests, r-test glue-codes/openfast/5MW_Land_DLL_WTurb/
NRELOffshrBsline5MW_Onshore_ElastoDyn.dat). The rotor inertia 38,759,227 kg m^2 is not a
table entry of the report: ElastoDyn computes it from the hub inertia (115,926 kg m^2) and the
blade mass distribution (its summary file's "Rotor Inertia"). These give f_n = 2.22 Hz and
zeta = 0.050 (:func:`drivetrain_modes`). See docs/drivetrain.md. Pure library: numpy and
numba, no file I/O, no global mutable state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from gearcm.checks import finite, non_negative, positive

from .wind import (
    _DEG_TO_RAD,
    NREL5MW,
    _aero_torque_kernel,
    _cp_coefficients,
    _freeze_series,
    _pitch_constants,
    _pitch_integral,
    _pitch_step,
    _rate_limited,
    _torque_command,
    _TorqueLaw,
    steady_operating_point,
)

__all__ = [
    "MAX_SUBSTEP",
    "Drivetrain",
    "DrivetrainResponse",
    "TorsionalMode",
    "drivetrain_modes",
    "simulate_drivetrain",
    "torque_driven_drivetrain",
]

MAX_SUBSTEP = 1.0e-3  # s, upper bound of the Runge-Kutta sub-step
_MODE_STEP = 0.3  # h |lambda|max: RK4 amplitude error ~ (h lambda)^6 / 144 per step, ~5e-6


# --------------------------------------------------------------------------------------------
# Parameters and linear analysis
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Drivetrain:
    """Two-mass torsional drivetrain: rotor, LSS spring-damper, ideal gearbox, generator.

    Attributes
    ----------
    rotor_inertia : float
        J_r, hub and blades about the LSS [kg m^2] (NREL 5-MW: 38,759,227, FAST's rotor inertia).
    generator_inertia : float
        J_g, generator (and HSS) about the HSS [kg m^2] (534.116; report Table 5-1).
    shaft_stiffness : float
        K, equivalent drive-shaft torsional spring cast to the LSS [N m/rad] (867,637,000).
    shaft_damping : float
        C, equivalent drive-shaft torsional damper cast to the LSS [N m s/rad], >= 0 (6,215,000).
    turbine : NREL5MW
        Aerodynamics (Cp surface, rotor size, air density) and the torque and pitch
        controllers. Its own ``rotor_inertia`` and ``generator_inertia`` (used by the one-mass
        :func:`~gearcm.simulate.wind.rotor_torque`) are not used here.

    Raises
    ------
    ValueError
        Naming the field, if a value is not finite and positive (damping: non-negative).
    """

    rotor_inertia: float = 38_759_227.0
    generator_inertia: float = 534.116
    shaft_stiffness: float = 867_637_000.0
    shaft_damping: float = 6_215_000.0
    turbine: NREL5MW = field(default_factory=NREL5MW)

    def __post_init__(self) -> None:
        for name in ("rotor_inertia", "generator_inertia", "shaft_stiffness"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        damping = non_negative("shaft_damping", self.shaft_damping, unit="N m s/rad")
        object.__setattr__(self, "shaft_damping", damping)
        if not isinstance(self.turbine, NREL5MW):
            raise ValueError(f"turbine must be an NREL5MW, got {type(self.turbine).__name__}")

    @property
    def gearbox_ratio(self) -> float:
        """N = w_g / w_r [-]: the turbine's (97), on whose high-speed shaft the controllers act."""
        return self.turbine.gearbox_ratio

    @property
    def equivalent_inertia(self) -> float:
        """J_eq = J_r N^2 J_g / (J_r + N^2 J_g) [kg m^2 about the LSS], the torsional mode's inertia."""
        jg_lss = self.gearbox_ratio**2 * self.generator_inertia
        return self.rotor_inertia * jg_lss / (self.rotor_inertia + jg_lss)

    @property
    def total_inertia(self) -> float:
        """J_r + N^2 J_g [kg m^2 about the LSS], the rigid-body (one-mass) inertia."""
        return self.rotor_inertia + self.gearbox_ratio**2 * self.generator_inertia


@dataclass(frozen=True)
class TorsionalMode:
    """Free-free torsional mode of a :class:`Drivetrain` (external torques held constant).

    Attributes
    ----------
    natural_frequency : float
        f_n = w_n / (2 pi) [Hz], w_n^2 = K (1/J_r + 1/(N^2 J_g)).
    damping_ratio : float
        zeta = C w_n / (2 K) [-].
    damped_frequency : float
        f_d = f_n sqrt(1 - zeta^2) [Hz]; 0 if the mode is overdamped (zeta >= 1).
    """

    natural_frequency: float
    damping_ratio: float
    damped_frequency: float


def drivetrain_modes(drivetrain: Drivetrain = Drivetrain()) -> TorsionalMode:
    """Closed-form free-free torsional mode of the two-mass drivetrain.

    The rigid-body mode (w = 0) carries the mean rotation; the relative motion phi obeys
    J_eq phi'' + C phi' + K phi = forcing, with J_eq = J_r N^2 J_g / (J_r + N^2 J_g):

        w_n^2 = K (1/J_r + 1/(N^2 J_g)),   zeta = C w_n / (2 K),   w_d = w_n sqrt(1 - zeta^2)

    The aerodynamic and generator-torque slopes (aerodynamic damping, the torque law's
    dT/dw) are not included: they are small against K and C and act mainly on the rigid-body
    mode.

    Parameters
    ----------
    drivetrain : Drivetrain
        Inertias, spring, damper and ratio.

    Returns
    -------
    TorsionalMode
        Natural and damped frequency [Hz] and damping ratio [-] (NREL 5-MW: 2.22 Hz, 0.050).

    Examples
    --------
    >>> mode = drivetrain_modes(Drivetrain())
    >>> round(mode.natural_frequency, 2), round(mode.damping_ratio, 3)
    (2.22, 0.05)
    """
    omega_n = math.sqrt(drivetrain.shaft_stiffness / drivetrain.equivalent_inertia)
    zeta = drivetrain.shaft_damping * omega_n / (2.0 * drivetrain.shaft_stiffness)
    damped = omega_n * math.sqrt(1.0 - zeta * zeta) if zeta < 1.0 else 0.0
    return TorsionalMode(
        natural_frequency=omega_n / (2.0 * math.pi),
        damping_ratio=zeta,
        damped_frequency=damped / (2.0 * math.pi),
    )


def _max_substep(drivetrain: Drivetrain) -> float:
    """Largest RK4 sub-step [s]: 1 ms and 0.3 / |lambda|max of the torsional mode."""
    mode = drivetrain_modes(drivetrain)
    omega_n = 2.0 * math.pi * mode.natural_frequency
    zeta = mode.damping_ratio
    fastest = omega_n * (zeta + math.sqrt(zeta * zeta - 1.0)) if zeta > 1.0 else omega_n
    return min(MAX_SUBSTEP, _MODE_STEP / fastest)


# --------------------------------------------------------------------------------------------
# Response
# --------------------------------------------------------------------------------------------

_FIELDS = (
    "time",
    "wind_speed",
    "rotor_speed",
    "generator_speed",
    "generator_angle",
    "shaft_torque",
    "generator_torque",
    "pitch",
    "aero_torque",
)


@dataclass(frozen=True, eq=False)
class DrivetrainResponse:
    """Time series of the two-mass drivetrain, all shape (n,), read-only arrays.

    Sample k is the state at t_k = k * output_step; pitch and generator torque are the
    controller outputs in effect from t_k on (after the controller update at t_k).

    Attributes
    ----------
    time : s, 0, output_step, 2 output_step, ...
    wind_speed : m/s, hub-height wind at t_k (linearly interpolated input); NaN for
        :func:`torque_driven_drivetrain`
    rotor_speed : rad/s, w_r (LSS, rotor side of the shaft spring)
    generator_speed : rad/s, w_g (HSS)
    generator_angle : rad, theta_g, the integral of ``generator_speed`` from 0 at t = 0
    shaft_torque : N m, T_s = K phi + C (w_r - w_g / N), LSS torque into the gearbox
    generator_torque : N m, T_gen on the HSS
    pitch : deg, collective blade pitch; NaN for :func:`torque_driven_drivetrain`
    aero_torque : N m, aerodynamic (or prescribed) torque on the rotor, LSS
    """

    time: np.ndarray
    wind_speed: np.ndarray
    rotor_speed: np.ndarray
    generator_speed: np.ndarray
    generator_angle: np.ndarray
    shaft_torque: np.ndarray
    generator_torque: np.ndarray
    pitch: np.ndarray
    aero_torque: np.ndarray

    def __post_init__(self) -> None:
        _freeze_series(self, _FIELDS)


# --------------------------------------------------------------------------------------------
# The integrator (one kernel for the controlled and the prescribed-torque drivetrain)
# --------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _interpolate(x: np.ndarray, j: int, f: float) -> float:
    """x linearly interpolated at fraction f in [0, 1] of the input step from sample j."""
    if f == 0.0:
        return x[j]
    return x[j] + f * (x[j + 1] - x[j])


@njit(cache=True, inline="always")
def _derivatives(
    twist: float, wr: float, wg: float, t_aero: float, t_gen: float, m: np.ndarray
) -> tuple[float, float, float]:
    """(phi', w_r', w_g') of the two-mass equations; m = (J_r, J_g, K, C, N)."""
    slip = wr - wg / m[4]
    shaft = m[2] * twist + m[3] * slip
    return slip, (t_aero - shaft) / m[0], (shaft / m[4] - t_gen) / m[1]


@njit(cache=True, inline="always")
def _torques(
    controlled: bool,
    first: np.ndarray,
    second: np.ndarray,
    j: int,
    f: float,
    wr: float,
    pitch_deg: float,
    t_gen: float,
    aero: np.ndarray,
    cp: np.ndarray,
) -> tuple[float, float]:
    """(T_aero, T_gen) at fraction f of input step j: from the wind and the controller, or prescribed."""
    if controlled:
        v = _interpolate(first, j, f)
        return _aero_torque_kernel(v, wr, pitch_deg, aero[0], aero[1], cp), t_gen
    return _interpolate(first, j, f), _interpolate(second, j, f)


@njit(cache=True)
def _drivetrain_loop(
    controlled: bool,
    first: np.ndarray,
    second: np.ndarray,
    dt: float,
    sub_in: int,
    sub_out: int,
    mech: np.ndarray,
    state: np.ndarray,
    controller: np.ndarray,
    aero: np.ndarray,
    cp: np.ndarray,
    law: np.ndarray,
    pitch_constants: np.ndarray,
) -> np.ndarray:
    """RK4 on (phi, w_r, w_g, theta_g) with sub-step h = dt / sub_in; a record every sub_out sub-steps.

    controlled: ``first`` is the wind speed [m/s] (``second`` unused), T_aero comes from the
    rotor aerodynamics at every stage and T_gen and the pitch from the controller, updated
    at the start of every sub-step. Otherwise ``first`` and ``second`` are T_aero [N m, LSS]
    and T_gen [N m, HSS]. Inputs are sampled every dt and interpolated linearly.
    mech = (J_r, J_g, K, C, N); state = (phi, w_r, w_g, theta_g) at t = 0; controller =
    (pitch [rad], PI integral, T_gen, torque rate limit [N m/s]); aero = (0.5 rho A, R).
    Returns rows (wind, w_r, w_g, theta_g, T_s, T_gen, pitch [deg], T_aero), shape (8, n_out).
    """
    total = (first.size - 1) * sub_in
    out = np.empty((8, total // sub_out + 1))
    h = dt / sub_in
    half = 0.5 * h
    twist, wr, wg, theta = state[0], state[1], state[2], state[3]
    pitch, integral, t_gen = controller[0], controller[1], controller[2]
    torque_step = controller[3] * h
    pitch_deg = math.nan
    for i in range(total + 1):
        j = i // sub_in
        r = i - j * sub_in
        if controlled:
            pitch, integral = _pitch_step(pitch, integral, wg, h, pitch_constants)
            pitch_deg = pitch / _DEG_TO_RAD
            t_gen = _rate_limited(t_gen, _torque_command(wg, pitch_deg, law), torque_step)
        f0 = r / sub_in
        if i % sub_out == 0:
            k = i // sub_out
            a1, g1 = _torques(controlled, first, second, j, f0, wr, pitch_deg, t_gen, aero, cp)
            out[0, k] = _interpolate(first, j, f0) if controlled else math.nan
            out[1, k] = wr
            out[2, k] = wg
            out[3, k] = theta
            out[4, k] = mech[2] * twist + mech[3] * (wr - wg / mech[4])
            out[5, k] = g1
            out[6, k] = pitch_deg
            out[7, k] = a1
        if i == total:
            break
        fm = (r + 0.5) / sub_in
        f1 = (r + 1.0) / sub_in
        a1, g1 = _torques(controlled, first, second, j, f0, wr, pitch_deg, t_gen, aero, cp)
        p1, r1, q1 = _derivatives(twist, wr, wg, a1, g1, mech)
        tw2, wr2, wg2 = twist + half * p1, wr + half * r1, wg + half * q1
        a2, g2 = _torques(controlled, first, second, j, fm, wr2, pitch_deg, t_gen, aero, cp)
        p2, r2, q2 = _derivatives(tw2, wr2, wg2, a2, g2, mech)
        tw3, wr3, wg3 = twist + half * p2, wr + half * r2, wg + half * q2
        a3, g3 = _torques(controlled, first, second, j, fm, wr3, pitch_deg, t_gen, aero, cp)
        p3, r3, q3 = _derivatives(tw3, wr3, wg3, a3, g3, mech)
        tw4, wr4, wg4 = twist + h * p3, wr + h * r3, wg + h * q3
        a4, g4 = _torques(controlled, first, second, j, f1, wr4, pitch_deg, t_gen, aero, cp)
        p4, r4, q4 = _derivatives(tw4, wr4, wg4, a4, g4, mech)
        sixth = h / 6.0
        theta += sixth * (wg + 2.0 * wg2 + 2.0 * wg3 + wg4)
        twist += sixth * (p1 + 2.0 * p2 + 2.0 * p3 + p4)
        wr += sixth * (r1 + 2.0 * r2 + 2.0 * r3 + r4)
        wg += sixth * (q1 + 2.0 * q2 + 2.0 * q3 + q4)
    return out


# --------------------------------------------------------------------------------------------
# Public simulations
# --------------------------------------------------------------------------------------------


def _series(name: str, values: np.ndarray, *, positive: bool = False) -> np.ndarray:
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 1-D array of numbers") from None
    if array.ndim != 1 or array.size < 2:
        raise ValueError(f"{name} must be a 1-D array of at least 2 samples, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must contain only finite values")
    if positive and np.any(array <= 0.0):
        raise ValueError(f"{name} must contain only positive values")
    return array


def _grid(drivetrain: object, time_step: float, output_step: float | None) -> tuple[int, int]:
    """Sub-steps per input step and per output step (RK4 step h = time_step / first)."""
    if not isinstance(drivetrain, Drivetrain):
        raise ValueError(f"drivetrain must be a Drivetrain, got {type(drivetrain).__name__}")
    dt = positive("time_step", time_step)
    out = dt if output_step is None else positive("output_step", output_step)
    h_max = _max_substep(drivetrain)
    ratio = out / dt if out >= dt else dt / out
    whole = round(ratio)
    if abs(ratio - whole) > 1e-9 * ratio:
        raise ValueError(f"output_step ({out} s) must be a whole multiple or a whole fraction of time_step ({dt} s)")
    if out >= dt:
        sub_in = math.ceil(dt / h_max * (1.0 - 1e-12))
        return sub_in, whole * sub_in
    sub_out = math.ceil(out / h_max * (1.0 - 1e-12))
    return whole * sub_out, sub_out


def _mechanics(d: Drivetrain) -> np.ndarray:
    return np.array([d.rotor_inertia, d.generator_inertia, d.shaft_stiffness, d.shaft_damping, d.gearbox_ratio])


def _response(out: np.ndarray, time_step: float, sub_in: int, sub_out: int) -> DrivetrainResponse:
    time = np.arange(out.shape[1]) * (time_step * sub_out / sub_in)
    return DrivetrainResponse(time, *out)


def simulate_drivetrain(
    wind_speed: np.ndarray,
    time_step: float,
    drivetrain: Drivetrain = Drivetrain(),
    output_step: float | None = None,
) -> DrivetrainResponse:
    """Two-mass drivetrain of the controlled NREL 5-MW turbine in a hub-height wind series.

    Solves the equations of the module docstring with T_aero = 0.5 rho pi R^2 V^3
    Cp(w_r R / V, beta) / w_r, the NREL 5-MW torque law T_gen(w_g, beta) (regions 1 1/2, 2,
    2 1/2, 3, rate limited) and the gain-scheduled PI pitch controller on the generator
    speed w_g, the same laws as :func:`gearcm.simulate.wind.rotor_torque`. RK4 with a fixed
    sub-step of at most 1 ms; the wind is interpolated linearly between its samples; the
    controller runs at every sub-step.

    Start: the steady operating point (:func:`~gearcm.simulate.wind.steady_operating_point`)
    of the first wind sample, w_g = N w_r, with the shaft pre-twisted to carry the steady
    torque, phi = N T_gen / K, the PI integrator and the torque rate limiter initialised to
    match and theta_g = 0: a constant wind gives constant outputs (to round-off).

    Parameters
    ----------
    wind_speed : array_like, shape (n,), n >= 2
        Hub-height wind speed [m/s] sampled every ``time_step``; values > 0.
    time_step : float
        Sampling interval of ``wind_speed`` [s], > 0.
    drivetrain : Drivetrain
        Inertias, shaft spring and damper, gearbox ratio and the turbine.
    output_step : float or None
        Interval of the returned samples [s]: a whole multiple or a whole fraction of
        ``time_step`` (None: ``time_step``). A fraction resolves the 2 Hz torsional mode when
        the wind comes at a coarse step.

    Returns
    -------
    DrivetrainResponse
        m = floor((n - 1) time_step / output_step) + 1 samples at t = 0, output_step, ...

    Raises
    ------
    ValueError
        Naming the argument: ``wind_speed`` not 1-D, shorter than 2, not finite or not
        positive; ``time_step`` or ``output_step`` not positive, or not commensurate;
        ``drivetrain`` not a :class:`Drivetrain`.

    Examples
    --------
    >>> import numpy as np
    >>> r = simulate_drivetrain(np.full(201, 8.0), 0.05)
    >>> r.generator_speed.shape
    (201,)
    >>> bool(np.ptp(r.generator_speed) < 1e-9 * r.generator_speed[0])
    True
    >>> round(float(r.generator_speed[0] / r.rotor_speed[0]), 6)
    97.0
    """
    wind = _series("wind_speed", wind_speed, positive=True)
    sub_in, sub_out = _grid(drivetrain, time_step, output_step)
    dt = float(time_step)
    turbine = drivetrain.turbine
    law = _TorqueLaw.of(turbine)
    steady = steady_operating_point(float(wind[0]), turbine)
    ratio = drivetrain.gearbox_ratio
    generator_speed = ratio * steady.rotor_speed
    rotor_speed = generator_speed / ratio  # so that w_r - w_g / N is exactly 0
    generator_torque = law.command(generator_speed, steady.pitch)
    twist = ratio * generator_torque / drivetrain.shaft_stiffness
    pitch = steady.pitch * _DEG_TO_RAD
    out = _drivetrain_loop(
        True,
        wind,
        wind,
        dt,
        sub_in,
        sub_out,
        _mechanics(drivetrain),
        np.array([twist, rotor_speed, generator_speed, 0.0]),
        np.array([pitch, _pitch_integral(pitch, turbine), generator_torque, turbine.generator_torque_rate_limit]),
        np.array([0.5 * turbine.air_density * turbine.rotor_area, turbine.rotor_radius]),
        _cp_coefficients(turbine.power_coefficient_model),
        law.constants,
        _pitch_constants(turbine),
    )
    return _response(out, dt, sub_in, sub_out)


def torque_driven_drivetrain(
    aero_torque: np.ndarray,
    generator_torque: np.ndarray,
    time_step: float,
    drivetrain: Drivetrain = Drivetrain(),
    initial_speeds: tuple[float, float] = (0.0, 0.0),
    *,
    initial_twist: float = 0.0,
    output_step: float | None = None,
) -> DrivetrainResponse:
    """The same two-mass drivetrain driven by prescribed torques (no aerodynamics, no controller).

    The integrator of :func:`simulate_drivetrain` with T_aero(t) and T_gen(t) taken from the
    arrays (linear between samples) instead of the rotor and the controller: the form the
    closed-form checks use (step and frequency responses of the linear 2-DOF system).

    Parameters
    ----------
    aero_torque : array_like, shape (n,), n >= 2
        Torque on the rotor [N m, LSS] every ``time_step``.
    generator_torque : array_like, shape (n,)
        Generator reaction torque [N m, HSS] every ``time_step`` (positive brakes the
        generator).
    time_step : float
        Sampling interval of the torques [s], > 0.
    drivetrain : Drivetrain
        Inertias, shaft spring and damper and gearbox ratio (the turbine is not used).
    initial_speeds : (float, float)
        (w_r, w_g) at t = 0 [rad/s].
    initial_twist : float
        phi = theta_r - theta_g / N at t = 0 [rad] (keyword only; 0: shaft unloaded).
    output_step : float or None
        As in :func:`simulate_drivetrain`.

    Returns
    -------
    DrivetrainResponse
        ``wind_speed`` and ``pitch`` are NaN; ``aero_torque`` and ``generator_torque`` are the
        inputs at the output times.

    Raises
    ------
    ValueError
        Naming the argument, for arrays that are not 1-D, of different lengths or not
        finite, a bad step, or initial values that are not finite.
    """
    aero = _series("aero_torque", aero_torque)
    generator = _series("generator_torque", generator_torque)
    if generator.shape != aero.shape:
        raise ValueError(f"generator_torque must have the shape of aero_torque {aero.shape}, got {generator.shape}")
    try:
        rotor_speed, generator_speed = initial_speeds
    except (TypeError, ValueError):
        raise ValueError(f"initial_speeds must be a pair (w_r, w_g) in rad/s, got {initial_speeds!r}") from None
    state = np.array(
        [
            finite("initial_twist", initial_twist),
            finite("initial_speeds", rotor_speed),
            finite("initial_speeds", generator_speed),
            0.0,
        ]
    )
    sub_in, sub_out = _grid(drivetrain, time_step, output_step)
    dt = float(time_step)
    out = _drivetrain_loop(
        False,
        aero,
        generator,
        dt,
        sub_in,
        sub_out,
        _mechanics(drivetrain),
        state,
        np.zeros(4),
        np.zeros(2),
        np.zeros(7),
        np.zeros(11),
        np.zeros(7),
    )
    return _response(out, dt, sub_in, sub_out)
