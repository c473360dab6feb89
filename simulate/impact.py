"""Four-inertia impact-meshing gear train (seed 001; research notes gear-models.md, sect. 4).

A drive (x3), gear 1 (x1), gear 2 (x2) and a load (x4) on the line of action, as
displacements relative to the mean rotation: x_i = r theta_i with r = r_b1 on the drive side
(x3, x1) and r_b2 on the load side (x2, x4), masses m_i = J_i / r^2, line stiffnesses
k3 = K3 / r_b1^2, k4 = K4 / r_b2^2 from the torsional shaft stiffnesses K3, K4 (N m/rad):

    m3 x3'' + c3 (x3' - x1') + k3 (x3 - x1) =  F_in(t)
    m1 x1'' - c3 (x3' - x1') - k3 (x3 - x1) + P = 0
    m2 x2'' + c4 (x2' - x4') + k4 (x2 - x4) - P = 0
    m4 x4'' - c4 (x2' - x4') - k4 (x2 - x4) = -F_out(t)

    F_in  = (F1 + F3 cos(w_f t + phi_f) + T_ext(t)) / r_b1,   F_out = (F2 + F4 cos(w_f t + phi_f)) / r_b2
    z = x1 - x2;  P = k(t)(z - b) + c z' (meshing on the drive flank), 0 (free, |z| < b),
                      k(t)(z + b) + c z' (meshing on the back flank)
    k(t) = (k0 + kw cos(w_m t + phi_m)) * crack(t),  w_m = 2 pi Z1 n / 60,  w_f = order * 2 pi n / 60

(F1, F2: constant drive and load torques; F3, F4: their fluctuation amplitudes, N m.) In the
relative coordinates u = x3 - x1, z, w = x2 - x4 the free rigid rotation drops out; the
state is (u, u', z, z', w, w'). Contact events (impact with restitution e, chatter
accumulation, meshing, separation, grazing) are handled in :mod:`simulate.impact_core`.

Damping: each coupling has a damping ratio of its own two-mass oscillator,
c = 2 zeta sqrt(k m_a m_b / (m_a + m_b)) (c3: drive-gear 1, c4: gear 2-load, c: the pair).

Dimensionless groups (reported by :meth:`ImpactTrain.groups`):

    Omega   = w_m / w_p,   w_p = sqrt(k0 / m_e), m_e = m1 m2 / (m1 + m2)   mesh frequency ratio
    epsilon = kw / k0                                                      stiffness modulation
    delta   = (F1 / r_b1) / (k0 b)                                         static mesh deflection / half backlash
    zeta    = c / (2 sqrt(k0 m_e))                                         mesh damping ratio
    e                                                                      restitution
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import numba
import numpy as np

from .gear_pair import crack_factor
from .impact_core import (
    C3,
    C4,
    CHATTER_TAU,
    CM,
    EV_ACCUMULATION,
    EV_GRAZE,
    EV_IMPACT,
    EV_MESH,
    EV_SEPARATION,
    FIN,
    FINA,
    FOUT,
    FOUTA,
    GRAZE_SPEED,
    HALF_BACKLASH,
    K0,
    K3,
    K4,
    KW,
    M1,
    M2,
    M3,
    M4,
    N_PARAMS,
    PHF,
    PHM,
    RESTITUTION,
    WF,
    WM,
    integrate_impact_train,
    largest_lyapunov_kernel,
    lyapunov_sweep_kernel,
    poincare_sweep_kernel,
)
from .params import GearPairGroups, TimeGrid, ToothCrack
from .recording import (
    SensorRecord,
    SimulationDiverged,
    add_sensor_noise,
    check_outputs,
    decimate,
    decimated_grid,
    kept_sensor_window,
    tacho_pulses,
    torque_fluctuation,
)

__all__ = [
    "EVENT_NAMES",
    "ImpactTrain",
    "ImpactResponse",
    "impact_grid",
    "impact_velocity_jump",
    "simulate_impact_train",
    "static_state",
    "largest_lyapunov_exponent",
    "poincare_sweep",
    "lyapunov_sweep",
    "state_scales",
    "impact_sensor_record",
    "crack_stiffness_factor",
]

EVENT_NAMES = {
    EV_IMPACT: "impact",
    EV_MESH: "mesh",
    EV_SEPARATION: "separation",
    EV_ACCUMULATION: "chatter_accumulation",
    EV_GRAZE: "graze",
}


@dataclass(frozen=True)
class ImpactTrain:
    """The four-inertia train in SI units (inertias kg m^2, radii m, stiffness N/m or N m/rad,
    backlash m (total, 2b), torques N m, speed r/min)."""

    inertia_drive: float
    inertia_gear1: float
    inertia_gear2: float
    inertia_load: float
    base_radius_gear1: float
    base_radius_gear2: float
    teeth_gear1: int
    teeth_gear2: int
    mesh_stiffness_mean: float  # k0, N/m
    mesh_stiffness_amplitude: float  # kw, N/m
    shaft_stiffness_drive: float  # K3, N m/rad
    shaft_stiffness_load: float  # K4, N m/rad
    damping_ratio_mesh: float
    damping_ratio_drive_shaft: float
    damping_ratio_load_shaft: float
    backlash: float  # 2b, m
    shaft_speed_rpm: float
    drive_torque: float = 400.0  # F1
    load_torque: float = 400.0  # F2
    drive_fluctuation: float = 0.0  # F3
    load_fluctuation: float = 0.0  # F4
    fluctuation_order: float = 1.0  # w_f / shaft frequency
    fluctuation_phase: float = 0.0  # rad
    mesh_stiffness_phase: float = 0.0  # rad
    restitution: float = 0.56
    chatter_tolerance: float = 1e-3  # tau as a fraction of the shortest natural period

    def __post_init__(self) -> None:
        positive = (
            "inertia_drive",
            "inertia_gear1",
            "inertia_gear2",
            "inertia_load",
            "base_radius_gear1",
            "base_radius_gear2",
            "mesh_stiffness_mean",
            "shaft_stiffness_drive",
            "shaft_stiffness_load",
            "shaft_speed_rpm",
            "chatter_tolerance",
            "fluctuation_order",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        for name in ("damping_ratio_mesh", "damping_ratio_drive_shaft", "damping_ratio_load_shaft", "backlash"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be >= 0, got {value!r}")
        if not 0 <= self.mesh_stiffness_amplitude < self.mesh_stiffness_mean:
            raise ValueError("mesh_stiffness_amplitude must lie in [0, mesh_stiffness_mean): k(t) must stay positive")
        if not 0 <= self.restitution <= 1:
            raise ValueError(f"restitution must lie in [0, 1], got {self.restitution!r}")
        if self.teeth_gear1 < 1 or self.teeth_gear2 < 1:
            raise ValueError("teeth_gear1 and teeth_gear2 must be positive integers")
        for name in (
            "drive_torque",
            "load_torque",
            "drive_fluctuation",
            "load_fluctuation",
            "fluctuation_phase",
            "mesh_stiffness_phase",
        ):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite")

    # ------------------------------------------------------------------ derived, SI
    @property
    def masses(self) -> tuple[float, float, float, float]:
        """Line-of-action masses (m1, m2, m3, m4) = (J1/r1^2, J2/r2^2, J3/r1^2, J4/r2^2), kg."""
        r1, r2 = self.base_radius_gear1, self.base_radius_gear2
        return (
            self.inertia_gear1 / r1**2,
            self.inertia_gear2 / r2**2,
            self.inertia_drive / r1**2,
            self.inertia_load / r2**2,
        )

    @property
    def equivalent_mass(self) -> float:
        """m_e = m1 m2 / (m1 + m2), kg."""
        m1, m2, _, _ = self.masses
        return m1 * m2 / (m1 + m2)

    @property
    def line_stiffness(self) -> tuple[float, float]:
        """(k3, k4) = (K3 / r_b1^2, K4 / r_b2^2), N/m."""
        r1, r2 = self.base_radius_gear1, self.base_radius_gear2
        return self.shaft_stiffness_drive / r1**2, self.shaft_stiffness_load / r2**2

    @property
    def damping_coefficients(self) -> tuple[float, float, float]:
        """(c3, c4, c), N s/m, from the damping ratios of the three two-mass oscillators."""
        m1, m2, m3, m4 = self.masses
        k3, k4 = self.line_stiffness
        c3 = 2 * self.damping_ratio_drive_shaft * math.sqrt(k3 * m3 * m1 / (m3 + m1))
        c4 = 2 * self.damping_ratio_load_shaft * math.sqrt(k4 * m2 * m4 / (m2 + m4))
        c = 2 * self.damping_ratio_mesh * math.sqrt(self.mesh_stiffness_mean * self.equivalent_mass)
        return c3, c4, c

    @property
    def half_backlash(self) -> float:
        return self.backlash / 2

    @property
    def shaft_frequency(self) -> float:
        """Drive shaft (gear 1) frequency, Hz."""
        return self.shaft_speed_rpm / 60.0

    @property
    def mesh_frequency(self) -> float:
        """Z1 * shaft frequency, Hz."""
        return self.teeth_gear1 * self.shaft_frequency

    @property
    def mesh_period(self) -> float:
        """s."""
        return 1.0 / self.mesh_frequency

    @property
    def pair_frequency(self) -> float:
        """w_p = sqrt(k0 / m_e), rad/s: the gear pair alone on its mean mesh stiffness."""
        return math.sqrt(self.mesh_stiffness_mean / self.equivalent_mass)

    def stiffness_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, C, K) of the linear 3-DOF relative system in contact, q = (u, z, w): M q'' + C q' + K q = f.

        Obtained from the absolute equations with the mean mesh stiffness; used for the
        modal frequencies and for checks against the smooth linear model.
        """
        m1, m2, m3, m4 = self.masses
        k3, k4 = self.line_stiffness
        c3, c4, c = self.damping_coefficients
        # Relative accelerations as a linear map of (S3, P, S4): u'' = F/m3 - (1/m3 + 1/m1) S3 + P/m1 ...
        a = np.array(
            [
                [-(1 / m3 + 1 / m1), 1 / m1, 0.0],
                [1 / m1, -(1 / m1 + 1 / m2), 1 / m2],
                [0.0, 1 / m2, -(1 / m2 + 1 / m4)],
            ]
        )
        # (S3, P, S4) = diag(k3, k0, k4) q + diag(c3, c, c4) q'  (P without its -k0 b offset).
        stiff = -a @ np.diag([k3, self.mesh_stiffness_mean, k4])
        damp = -a @ np.diag([c3, c, c4])
        return np.eye(3), damp, stiff

    def natural_frequencies(self) -> np.ndarray:
        """Undamped natural frequencies of the train in contact (mean stiffness), rad/s, (3,)."""
        _, _, stiff = self.stiffness_matrices()
        return np.sort(np.sqrt(np.abs(np.linalg.eigvals(stiff).real)))

    @cached_property
    def highest_natural_frequency(self) -> float:
        """The mesh mode's natural frequency, rad/s: sets the step, the chatter threshold and the
        velocity scale. Independent of the speed; cached (``replace`` makes a fresh instance)."""
        return float(self.natural_frequencies()[-1])

    def groups(self) -> dict[str, float]:
        """The dimensionless groups of the module docstring."""
        return {
            "mesh_frequency_ratio": 2 * math.pi * self.mesh_frequency / self.pair_frequency,
            "stiffness_modulation": self.mesh_stiffness_amplitude / self.mesh_stiffness_mean,
            "static_deflection_ratio": (self.drive_torque / self.base_radius_gear1)
            / (self.mesh_stiffness_mean * self.half_backlash)
            if self.backlash > 0
            else math.inf,
            "mesh_damping_ratio": self.damping_ratio_mesh,
            "restitution": self.restitution,
        }

    def with_speed(self, rpm: float) -> ImpactTrain:
        return replace(self, shaft_speed_rpm=float(rpm))

    def packed(self) -> np.ndarray:
        """The parameter vector of the compiled kernels, shape (N_PARAMS,)."""
        p = np.zeros(N_PARAMS)
        m1, m2, m3, m4 = self.masses
        k3, k4 = self.line_stiffness
        c3, c4, c = self.damping_coefficients
        r1, r2 = self.base_radius_gear1, self.base_radius_gear2
        shaft = 2 * math.pi * self.shaft_frequency
        p[M1], p[M2], p[M3], p[M4] = m1, m2, m3, m4
        p[K3], p[K4], p[C3], p[C4], p[CM] = k3, k4, c3, c4, c
        p[K0], p[KW] = self.mesh_stiffness_mean, self.mesh_stiffness_amplitude
        p[WM], p[PHM] = self.teeth_gear1 * shaft, self.mesh_stiffness_phase
        p[FIN], p[FOUT] = self.drive_torque / r1, self.load_torque / r2
        p[FINA], p[FOUTA] = self.drive_fluctuation / r1, self.load_fluctuation / r2
        p[WF], p[PHF] = self.fluctuation_order * shaft, self.fluctuation_phase
        p[HALF_BACKLASH] = self.half_backlash
        p[RESTITUTION] = self.restitution
        shortest = 2 * math.pi / self.highest_natural_frequency
        p[CHATTER_TAU] = self.chatter_tolerance * shortest
        # Approach speeds below this are arrivals at rest: 1e-12 of the speed scale b w_max.
        p[GRAZE_SPEED] = 1e-12 * max(self.half_backlash, 1e-9) * self.highest_natural_frequency
        return p


def impact_velocity_jump(velocities: np.ndarray, masses: tuple[float, float], restitution: float) -> np.ndarray:
    """Relative-coordinate velocity jump of an impact: (u', z', w')+ from (u', z', w')-.

    Momenta of m1, m2 conserved and z'+ = -e z'-:  u'+ = u'- + (1+e) m2/(m1+m2) z'-,
    z'+ = -e z'-,  w'+ = w'- + (1+e) m1/(m1+m2) z'-. ``velocities`` has shape (..., 3).
    This is the law the compiled kernel applies; it is exposed for checks.
    """
    m1, m2 = masses
    v = np.array(velocities, dtype=np.float64, copy=True)
    vz = v[..., 1].copy()
    v[..., 0] += (1 + restitution) * m2 / (m1 + m2) * vz
    v[..., 2] += (1 + restitution) * m1 / (m1 + m2) * vz
    v[..., 1] = -restitution * vz
    return v


def static_state(train: ImpactTrain) -> np.ndarray:
    """The steadily accelerating equilibrium under the mean loads, teeth on the drive flank.

    All four bodies share the acceleration alpha = (F_in - F_out) / sum m, so
    u = (F_in - m3 alpha) / k3, w = (F_out + m4 alpha) / k4, P = k3 u - m1 alpha,
    z = b + P / k0 (at the mean mesh stiffness). Returns (u, u', z, z', w, w'), shape (6,).
    """
    m1, m2, m3, m4 = train.masses
    k3, k4 = train.line_stiffness
    fin = train.drive_torque / train.base_radius_gear1
    fout = train.load_torque / train.base_radius_gear2
    alpha = (fin - fout) / (m1 + m2 + m3 + m4)
    u = (fin - m3 * alpha) / k3
    w = (fout + m4 * alpha) / k4
    force = k3 * u - m1 * alpha
    z = train.half_backlash + force / train.mesh_stiffness_mean
    return np.array([u, 0.0, z, 0.0, w, 0.0])


def impact_grid(
    train: ImpactTrain, *, min_samples_per_mesh: int = 32, steps_per_natural_period: int = 32
) -> tuple[float, int]:
    """Integration step (s) and samples per mesh period, an integer so that the stroboscopic
    (Poincaré) samples fall on grid points: N = max(min_samples_per_mesh,
    ceil(T_mesh / (T_min / steps_per_natural_period))), step = T_mesh / N, where T_min is
    the shortest natural period in contact."""
    shortest = 2 * math.pi / train.highest_natural_frequency
    n = max(int(min_samples_per_mesh), math.ceil(train.mesh_period / (shortest / steps_per_natural_period) - 1e-9))
    return train.mesh_period / n, n


@dataclass(frozen=True)
class ImpactResponse:
    """Response on the grid t_k = k step, k = 1..n (s), from the initial state at t = 0.

    ``states`` (n, 6) = (u, u', z, z', w, w') in m and m/s; ``modes`` (n,) the contact mode
    (0 free, +-1 meshing, +-2 chatter tail); ``acceleration`` z'' (m/s^2, smooth part: the
    impulses of the impacts are jumps of z', not samples); ``mesh_force`` P (N);
    ``stiffness`` k(t) with the crack (N/m); ``drive_torque`` F1 + F3 cos + T_ext (N m).
    Events: ``event_times`` (s), ``event_kinds`` (see EVENT_NAMES), ``event_values``
    (approach speed m/s for impacts, accumulation time s for chatter).
    """

    times: np.ndarray
    states: np.ndarray
    modes: np.ndarray
    acceleration: np.ndarray
    mesh_force: np.ndarray
    stiffness: np.ndarray
    drive_torque: np.ndarray
    event_times: np.ndarray
    event_kinds: np.ndarray
    event_values: np.ndarray
    n_events: int
    n_impacts: int
    final_state: np.ndarray = field(repr=False)
    final_mode: int = 0
    final_stuck_end: float = 0.0

    @property
    def z(self) -> np.ndarray:
        return self.states[:, 2]

    @property
    def z_velocity(self) -> np.ndarray:
        return self.states[:, 3]

    def events(self, kind: int) -> np.ndarray:
        """Times (s) of the logged events of one kind."""
        return self.event_times[self.event_kinds == kind]


def _crack_groups(train: ImpactTrain) -> GearPairGroups:
    # ToothCrack is defined in the time unit of GearPairGroups; with "w_n = 1 rad/s" that
    # unit is the second, and Omega is the mesh frequency in rad/s.
    return GearPairGroups(
        mesh_frequency_ratio=2 * math.pi * train.mesh_frequency,
        teeth_driving=train.teeth_gear1,
        teeth_driven=train.teeth_gear2,
    )


def crack_stiffness_factor(train: ImpactTrain, crack: ToothCrack, grid: TimeGrid) -> np.ndarray:
    """Mesh stiffness multiplier of a cracked tooth at t = 0 and the grid times, shape (n + 1,).

    Same semantics as the Kahraman-Singh model (simulate.gear_pair.crack_factor): once per
    revolution of the cracked gear, a drop by the severity that recovers linearly over
    ``recovery_mesh_periods``. ``grid`` is in seconds.
    """
    factor = crack_factor(_crack_groups(train), crack, grid)
    return np.concatenate(([1.0], factor))


def simulate_impact_train(
    train: ImpactTrain,
    grid: TimeGrid,
    *,
    crack: ToothCrack | None = None,
    drive_torque_extra: np.ndarray | None = None,
    initial_state: np.ndarray | None = None,
    initial_mode: int | None = None,
    event_capacity: int = 200_000,
    store_start: int = 1,
    store_stride: int = 1,
    start_time: float = 0.0,
    continue_from: ImpactResponse | None = None,
) -> ImpactResponse:
    """Simulate the train on ``grid`` (step in s; samples at k step, k = 1..n).

    By default the run starts at rest at the centre of the backlash with unloaded shafts
    (the paper's start-up), the loads applied at t = 0. ``drive_torque_extra`` (N m, shape
    (n + 1,), at t = 0 and the grid times) is added to the drive torque, e.g. a turbulent
    torque fluctuation. ``store_start``/``store_stride`` keep grid samples k = store_start,
    store_start + stride, ... only (long runs). ``continue_from`` continues a previous
    response from its end: its final state, mode, time and a chatter tail in progress
    (in place of ``initial_state``, ``initial_mode`` and ``start_time``).
    """
    p = train.packed()
    n = grid.n_samples
    stuck_end0 = start_time
    if continue_from is not None:
        if initial_state is not None or initial_mode is not None or start_time != 0.0:
            raise ValueError("continue_from replaces initial_state, initial_mode and start_time")
        initial_state, initial_mode = continue_from.final_state, continue_from.final_mode
        start_time = float(continue_from.times[-1])
        stuck_end0 = continue_from.final_stuck_end
    if crack is not None and start_time != 0.0:
        raise ValueError("a cracked run starts at t = 0 (the crack windows are placed from there)")
    kfac = np.ones(1) if crack is None else crack_stiffness_factor(train, crack, grid)
    if drive_torque_extra is None:
        extra = np.zeros(1)
    else:
        extra = np.asarray(drive_torque_extra, dtype=np.float64)
        if extra.shape != (n + 1,):
            raise ValueError(f"drive_torque_extra has shape {extra.shape}, expected ({n + 1},)")
        extra = extra / train.base_radius_gear1
    if initial_state is None:
        y0 = np.zeros(6)
    else:
        y0 = np.asarray(initial_state, dtype=np.float64)
        if y0.shape != (6,):
            raise ValueError("initial_state must be (u, u', z, z', w, w')")
    if initial_mode is None:
        b = train.half_backlash
        initial_mode = 0 if abs(y0[2]) < b else (1 if y0[2] >= 0 else -1)
    out = integrate_impact_train(
        p,
        float(start_time),
        grid.step,
        n,
        int(grid.substeps),
        y0,
        int(initial_mode),
        float(stuck_end0),
        np.ascontiguousarray(kfac),
        np.ascontiguousarray(extra),
        int(store_start),
        int(store_stride),
        int(event_capacity),
    )
    states, modes, accel, force, ev_t, ev_kind, ev_v, counters, final, mode, stuck_end = out
    logged = int(counters[2])
    k_index = np.arange(max(store_start, 1), n + 1, store_stride)[: states.shape[0]]
    times = start_time + k_index * grid.step
    shaft = 2 * math.pi * train.shaft_frequency
    stiffness = train.mesh_stiffness_mean + train.mesh_stiffness_amplitude * np.cos(
        train.teeth_gear1 * shaft * times + train.mesh_stiffness_phase
    )
    if crack is not None:
        stiffness = stiffness * kfac[k_index]
    torque = train.drive_torque + train.drive_fluctuation * np.cos(
        train.fluctuation_order * shaft * times + train.fluctuation_phase
    )
    if drive_torque_extra is not None:
        torque = torque + np.asarray(drive_torque_extra)[k_index]
    return ImpactResponse(
        times=times,
        states=states,
        modes=modes,
        acceleration=accel,
        mesh_force=force,
        stiffness=stiffness,
        drive_torque=torque,
        event_times=ev_t[:logged],
        event_kinds=ev_kind[:logged],
        event_values=ev_v[:logged],
        n_events=int(counters[0]),
        n_impacts=int(counters[1]),
        final_state=final,
        final_mode=int(mode),
        final_stuck_end=float(stuck_end),
    )


def state_scales(train: ImpactTrain) -> np.ndarray:
    """Scales of (u, u', z, z', w, w') for distances in state space: each displacement by
    its static value (or the half backlash for z), each velocity by that times w_max."""
    static = static_state(train)
    w_max = train.highest_natural_frequency
    length = np.array([abs(static[0]), abs(static[2]), abs(static[4])])
    length = np.maximum(length, max(train.half_backlash, 1e-9))
    return np.array([length[0], length[0] * w_max, length[1], length[1] * w_max, length[2], length[2] * w_max])


def largest_lyapunov_exponent(
    train: ImpactTrain,
    *,
    transient_periods: int,
    periods: int,
    initial_state: np.ndarray | None = None,
    separation: float = 1e-5,
    min_samples_per_mesh: int = 32,
    steps_per_natural_period: int = 32,
) -> tuple[float, int]:
    """Largest Lyapunov exponent (1/s) of the train at its speed, and the renormalisations used.

    Benettin's two-trajectory method (see impact_core.largest_lyapunov_kernel) with the
    initial separation ``separation`` in the scaled state of :func:`state_scales`, measured
    and renormalised once per mesh period over ``periods`` mesh periods after
    ``transient_periods``. Multiply by the mesh period for the exponent per period.
    """
    step, n = impact_grid(
        train, min_samples_per_mesh=min_samples_per_mesh, steps_per_natural_period=steps_per_natural_period
    )
    y0 = np.zeros(6) if initial_state is None else np.asarray(initial_state, dtype=np.float64)
    exponent, renorms = largest_lyapunov_kernel(
        train.packed(), step, n, int(transient_periods), int(periods), y0, state_scales(train), float(separation)
    )
    return float(exponent), int(renorms)


def poincare_sweep(
    train: ImpactTrain,
    speeds_rpm: np.ndarray,
    *,
    transient_periods: int,
    kept_periods: int,
    min_samples_per_mesh: int = 32,
    steps_per_natural_period: int = 32,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stroboscopic (z, z') once per mesh period after the transient, for each speed.

    Each speed starts from rest at the backlash centre (as the paper's runs). Runs in
    parallel over speeds (numba prange). Returns points (n_speeds, kept_periods, 2) in m and
    m/s, modes (n_speeds, kept_periods), impact counts (n_speeds,).
    """
    speeds = np.asarray(speeds_rpm, dtype=np.float64)
    params, steps, per, _ = _sweep_inputs(train, speeds, min_samples_per_mesh, steps_per_natural_period)
    return poincare_sweep_kernel(
        params, steps, per, int(transient_periods), int(kept_periods), np.zeros(6), numba.get_num_threads()
    )


def _sweep_inputs(train: ImpactTrain, speeds: np.ndarray, min_samples_per_mesh: int, steps_per_natural_period: int):
    params = np.empty((speeds.size, N_PARAMS))
    steps = np.empty(speeds.size)
    per = np.empty(speeds.size, dtype=np.int64)
    scales = np.empty((speeds.size, 6))
    for i, rpm in enumerate(speeds):
        t = train.with_speed(rpm)
        params[i] = t.packed()
        scales[i] = state_scales(t)
        steps[i], per[i] = impact_grid(
            t, min_samples_per_mesh=min_samples_per_mesh, steps_per_natural_period=steps_per_natural_period
        )
    return params, steps, per, scales


def lyapunov_sweep(
    train: ImpactTrain,
    speeds_rpm: np.ndarray,
    *,
    transient_periods: int,
    periods: int,
    separation: float = 1e-5,
    min_samples_per_mesh: int = 32,
    steps_per_natural_period: int = 32,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`largest_lyapunov_exponent` at each speed (from rest), in parallel over speeds.
    Returns exponents (1/s) and renormalisation counts, each (n_speeds,)."""
    speeds = np.asarray(speeds_rpm, dtype=np.float64)
    params, steps, per, scales = _sweep_inputs(train, speeds, min_samples_per_mesh, steps_per_natural_period)
    return lyapunov_sweep_kernel(
        params,
        steps,
        per,
        int(transient_periods),
        int(periods),
        np.zeros(6),
        scales,
        float(separation),
        numba.get_num_threads(),
    )


def impact_sensor_record(
    train: ImpactTrain,
    *,
    revolutions: float,
    transient_revolutions: float,
    sample_rate: float | None = None,
    min_samples_per_mesh: int = 32,
    steps_per_natural_period: int = 32,
    substeps: int = 1,
    crack: ToothCrack | None = None,
    torque_time: np.ndarray | None = None,
    torque: np.ndarray | None = None,
    torque_scale: float | None = None,
    timing: str = "workflow",
    start_time: float = 0.0,
    record_samples: int | None = None,
    outputs: tuple[str, ...] = ("acceleration", "torque", "mesh_stiffness", "shaft_angle", "tacho"),
    tacho_pulses_per_revolution: int = 1,
    snr_db: float | None = None,
    noise_rng: np.random.Generator | None = None,
    label: str = "run",
) -> SensorRecord:
    """Simulate the train from rest and return SI sensor channels (simulate.recording.SensorRecord).

    Channels: "acceleration" z'' (m/s^2, relative acceleration on the line of action, low-pass
    decimated), "transmission_error" z (m), "mesh_force" P (N), "torque" the drive torque
    (N m), "mesh_stiffness" k(t) with the crack (N/m), "shaft_angle" of gear 1 (rad), "tacho".
    The first ``transient_revolutions`` of gear 1 are dropped. A turbulent torque series
    (``torque_time`` s, ``torque`` N m) adds ``torque_scale`` (T - mean T) to the drive
    torque; ``torque_scale`` None means F1 / mean T, i.e. the series' relative fluctuation
    applied to F1. ``timing`` as simulate.recording.torque_fluctuation (times in s).
    """
    check_outputs(tuple(outputs))
    step_max, _ = impact_grid(
        train, min_samples_per_mesh=min_samples_per_mesh, steps_per_natural_period=steps_per_natural_period
    )
    revolution = train.teeth_gear1 * train.mesh_period
    duration = revolutions * revolution
    if sample_rate is None:
        grid, decimation = TimeGrid.spanning(duration, step_max, substeps), 1
    else:
        grid, decimation = decimated_grid(duration, 1.0 / sample_rate, step_max, substeps)
    extra = None
    if torque is not None:
        if torque_time is None:
            raise ValueError("torque needs torque_time")
        query = np.concatenate(([0.0], grid.times))
        fluctuation = torque_fluctuation(
            torque_time, torque, query, timing=timing, span=duration, start_time=start_time
        )
        scale = train.drive_torque / float(np.mean(torque)) if torque_scale is None else torque_scale
        extra = scale * fluctuation
    response = simulate_impact_train(train, grid, crack=crack, drive_torque_extra=extra)
    if not (np.all(np.isfinite(response.states)) and np.all(np.isfinite(response.acceleration))):
        bad = int(np.argmax(~np.isfinite(response.acceleration) | ~np.all(np.isfinite(response.states), axis=1)))
        raise SimulationDiverged(f"{label}: the integration diverged at t = {response.times[bad]:.6g} s")
    first_sensor, record_samples = kept_sensor_window(
        grid.n_samples, grid.step, transient_revolutions * revolution, decimation, record_samples
    )
    keep = slice(first_sensor, first_sensor + record_samples)
    at = np.arange(first_sensor, first_sensor + record_samples) * decimation
    measured = {
        "acceleration": response.acceleration,
        "transmission_error": response.z,
        "mesh_force": response.mesh_force,
    }
    read = {"torque": response.drive_torque, "mesh_stiffness": response.stiffness}
    angle = 2 * math.pi * train.shaft_frequency * response.times[at]
    channels: dict[str, np.ndarray] = {}
    for name in outputs:
        if name in measured:
            values = decimate(measured[name], decimation)[keep]
        elif name in read:
            values = read[name][at]
        elif name == "shaft_angle":
            values = angle
        else:
            values = tacho_pulses(angle, tacho_pulses_per_revolution)
        channels[name] = np.ascontiguousarray(values, dtype=np.float64)
    add_sensor_noise(channels, snr_db, noise_rng)
    rate = 1.0 / (grid.step * decimation)
    start = response.times[0] + first_sensor / rate
    return SensorRecord(rate, start, channels, response.n_events)
