"""Manufacturing errors of a gear as a transmission error of its own rotation angle.

The simulator's healthy gears are geometrically perfect, so a healthy recording has no
once-per-revolution content. A real gear has an eccentric base circle (run-out), teeth that
are not exactly one pitch apart (single pitch deviations) and flanks that are not exact
involutes (profile deviations). In Randall's gear-signal model these errors amplitude- and
phase-modulate the mesh harmonics at the shaft orders. This module gives, for one gear, the
manufacturing transmission error e(theta) of that gear -- metres along the line of action, a
smooth 2 pi periodic function of the gear's own rotation angle theta -- with its first two
angle derivatives, so that a caller can add it to the static transmission error forcing
(F_a = -d^2 e/dt^2 = -(e'' theta'^2 + e' theta'') at a variable speed) and phase-modulate the
mesh (mesh phase Z (theta + e(theta) / r_b)).

Sign: e > 0 means the flank of this gear that is in contact is recessed (material missing)
along the line of action, which increases r1 theta1 - r2 theta2 at contact, the sign of the
static transmission error e of ``params.py``. The pair's manufacturing error is then
e_1(theta_1) + e_2(theta_2), each gear with its own :class:`GearErrors` and seed.

The model, per gear with Z teeth (x = Z theta / 2 pi + 1/2 is the angle in pitches; the mesh
cycle of tooth k is k <= x < k + 1, so the middle of its single-contact zone is at
theta = 2 pi k / Z, where e = cos(alpha) P_k: mesh phase Z theta = 0 mod 2 pi is mid single
contact, where the simulator's k(t) = 1 - sum k_j cos(...) has its minimum for phi_j = 0):

    e(theta) = e_r cos(theta + phi_r)                                   run-out
             + sum_k w_k(x) [cos(alpha) P_k + a_k s_k(x)]              pitch and profile

* Run-out: ``runout`` is the eccentricity e_r of the base circle, so the radial run-out is
  F_r = 2 e_r. Only the component of the centre offset along the line of action moves the
  flank along it (an involute translated along its own normal moves by that amount; a
  translation across the line of action slides the flank along itself, to first order), and
  the offset turns with the gear through every direction: the projection factor is 1, the
  direction of the line of action only shifts the phase, which ``runout_phase`` absorbs.
* Pitch: P_k is the cumulative pitch deviation (position error) of tooth k on the reference
  circle, :func:`cumulative_pitch_deviations`; on the line of action it is cos(alpha) P_k
  (the base pitch is p cos(alpha)).
* Profile: a_k is the profile error amplitude of tooth k and s_k(x) = 4 u (1 - u) a parabola
  over the tooth's whole path of contact (contact_ratio pitches, u = 0 at first contact, 1 at
  last), zero at its ends and 1 in the middle of the single-contact zone. After the linear
  fit that the profile evaluation removes, its range is |a_k|: a_k is the profile form
  deviation f_falpha of tooth k. Profile deviations are measured along the line of action,
  so there is no cos(alpha).
* Transitions: w_k(x) are a partition of unity. Tooth k carries the mesh alone (w_k = 1) in
  its single-contact zone; over the double-contact zone of width (contact_ratio - 1) pitches
  centred on the cycle boundary x = k (theta = 2 pi (k - 1/2) / Z) the weight passes from
  tooth k - 1 to tooth k along the smootherstep S(t) = t^3 (10 - 15 t + 6 t^2) (continuous
  up to the second derivative). This stands in for the load sharing of the two pairs in
  contact; the unloaded error would be the larger of the two.

The function is sampled on a fine grid over one revolution, Fourier transformed, band-limited
to the orders n <= ``max_order`` (default 4 Z, four mesh harmonics) with a raised-cosine taper
over the upper half of the band so that the truncation does not ring, and differentiated
spectrally (i n, -n^2, -i n^3). :class:`GearErrorTable` keeps e, e', e'', e''' on the grid
and evaluates e, e', e'' at any angle by cubic Hermite interpolation (each from its value and
its derivative on the grid), error <= h^4 / 384 max|f''''| with h = 2 pi / N.

ISO 1328-1:2013 presets: :func:`iso1328_tolerances`, :func:`iso_grade_errors`
(docs/manufacturing.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gearcm.checks import finite, integer, non_negative, positive

#: Default number of grid points over one revolution (at least 32 per period of max_order).
DEFAULT_GRID_POINTS = 2**14
# Angles evaluated per pass of GearErrorTable.__call__.
_CHUNK = 2**15
#: ISO 1328-1:2013 flank tolerance classes.
ISO_GRADES = range(1, 12)
# Validity of the ISO 1328-1:2013 formulas (clause 1, Scope), in mm.
_ISO_MODULE_MM = (0.5, 70.0)
_ISO_DIAMETER_MM = (5.0, 15000.0)


@dataclass(frozen=True)
class GearErrors:
    """Manufacturing errors of one gear (SI; lengths in metres). All zero: a perfect gear.

    Attributes
    ----------
    runout : float
        Eccentricity e_r of the base circle, m (>= 0). The radial run-out measured with a
        probe in the tooth spaces is F_r = 2 e_r (the probe follows the centre offset, +-e_r).
        Transmission error e_r cos(theta + runout_phase) along the line of action.
    runout_phase : float
        Phase of the run-out term, rad (measured from the line of action's direction).
    pitch_deviation_rms : float
        Rms of the single pitch deviations f_p,i on the reference circle, m (>= 0); exact for
        every seed (:func:`pitch_deviations`).
    profile_deviation_rms : float
        Rms of the per-tooth profile form amplitudes a_i, m (>= 0); exact for every seed.
    seed : int
        Seed of this gear instance's random stream (``np.random.default_rng(seed)``); the
        pitch deviations are drawn first, then the profile amplitudes.
    pressure_angle : float
        Transverse pressure angle alpha, rad, in (0, pi/2); default 20 deg. Pitch deviations
        on the reference circle appear on the line of action times cos(alpha).
    contact_ratio : float
        Transverse contact ratio, in [1, 2]; default 1.5. The transition from one tooth to the
        next spans the double-contact zone, (contact_ratio - 1) of a pitch.
    """

    runout: float = 0.0
    runout_phase: float = 0.0
    pitch_deviation_rms: float = 0.0
    profile_deviation_rms: float = 0.0
    seed: int = 0
    pressure_angle: float = math.radians(20.0)
    contact_ratio: float = 1.5

    def __post_init__(self) -> None:
        non_negative("runout", self.runout, strict=True)
        finite("runout_phase", self.runout_phase, strict=True)
        non_negative("pitch_deviation_rms", self.pitch_deviation_rms, strict=True)
        non_negative("profile_deviation_rms", self.profile_deviation_rms, strict=True)
        integer("seed", self.seed, 0)
        finite("pressure_angle", self.pressure_angle, strict=True)
        if not 0.0 < self.pressure_angle < math.pi / 2:
            raise ValueError(f"pressure_angle must be in (0, pi/2) rad, got {self.pressure_angle!r}")
        finite("contact_ratio", self.contact_ratio, strict=True)
        if not 1.0 <= self.contact_ratio <= 2.0:
            raise ValueError(f"contact_ratio must be in [1, 2], got {self.contact_ratio!r}")

    @property
    def radial_runout(self) -> float:
        """Radial run-out F_r = 2 e_r, m."""
        return 2.0 * self.runout

    @property
    def is_perfect(self) -> bool:
        """True when every error amplitude is zero."""
        return self.runout == 0 and self.pitch_deviation_rms == 0 and self.profile_deviation_rms == 0


def _normalised_draw(rng: np.random.Generator, teeth: int, rms: float, *, zero_mean: bool) -> np.ndarray:
    draw = rng.standard_normal(teeth)
    if zero_mean:
        draw -= draw.mean()
    if rms == 0.0:
        return np.zeros(teeth)
    return draw * (rms / math.sqrt(float(np.mean(draw**2))))


def _draws(errors: GearErrors, teeth: int) -> tuple[np.ndarray, np.ndarray]:
    """(single pitch deviations, profile amplitudes) of the gear's random stream, m."""
    rng = np.random.default_rng(errors.seed)
    pitch = _normalised_draw(rng, teeth, errors.pitch_deviation_rms, zero_mean=True)
    profile = _normalised_draw(rng, teeth, errors.profile_deviation_rms, zero_mean=False)
    return pitch, profile


def pitch_deviations(errors: GearErrors, teeth: int) -> np.ndarray:
    """Single pitch deviations f_p,i of the gear, m, shape (teeth,).

    f_p,j is the deviation of the pitch from tooth j - 1 to tooth j (tooth -1 = tooth Z - 1)
    on the reference circle. Drawn from ``np.random.default_rng(errors.seed)`` (standard
    normal), minus their mean, since the pitches must close the circle (sum f_p,i = 0), and
    rescaled so that sqrt(mean(f_p,i^2)) is exactly ``errors.pitch_deviation_rms``.

    Parameters
    ----------
    errors : GearErrors
    teeth : int
        Number of teeth Z >= 2.
    """
    teeth = integer("teeth", teeth, 2)
    return _draws(errors, teeth)[0]


def cumulative_pitch_deviations(errors: GearErrors, teeth: int) -> np.ndarray:
    """Position errors P_k of the teeth on the reference circle, m, shape (teeth,).

    P_k = sum_{j <= k} f_p,j minus the mean over the teeth, so that sum P_k = 0 and
    f_p,k = P_k - P_{k-1} (cyclically). The range of P_k is the total cumulative pitch
    deviation F_p of the gear.
    """
    cumulative = np.cumsum(pitch_deviations(errors, teeth))
    return cumulative - cumulative.mean()


def profile_amplitudes(errors: GearErrors, teeth: int) -> np.ndarray:
    """Profile form amplitudes a_k of the teeth, m, shape (teeth,).

    Standard normal draws after the pitch deviations in the gear's stream, rescaled so their
    rms is exactly ``errors.profile_deviation_rms`` (their mean is kept: a mean profile error
    is a common mesh-harmonic error of every tooth).
    """
    teeth = integer("teeth", teeth, 2)
    return _draws(errors, teeth)[1]


def _smootherstep(t: np.ndarray) -> np.ndarray:
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


def mesh_error_samples(errors: GearErrors, teeth: int, grid_points: int) -> np.ndarray:
    """The pitch and profile part of e on theta_j = 2 pi j / N before band-limiting, m, (N,).

    sum_k w_k(x) [cos(alpha) P_k + a_k s_k(x)], x = Z theta / 2 pi + 1/2 (module docstring).
    """
    teeth = integer("teeth", teeth, 2)
    n = integer("grid_points", grid_points, 2)
    pitch, amplitude = _draws(errors, teeth)
    position = np.cumsum(pitch)
    position = (position - position.mean()) * math.cos(errors.pressure_angle)
    eps = errors.contact_ratio
    half = 0.5 * (eps - 1.0)
    x = np.arange(n) * (teeth / n) + 0.5

    def tooth(k: np.ndarray, at: np.ndarray) -> np.ndarray:
        # single-contact value of tooth k (unwrapped index) at pitch position ``at``
        u = (at - (k - half)) / eps
        return position[k % teeth] + amplitude[k % teeth] * (4.0 * u * (1.0 - u))

    values = tooth(np.floor(x).astype(np.int64), x)
    if half > 0.0:
        boundary = np.rint(x)
        offset = x - boundary
        near = np.abs(offset) < half
        b = boundary[near].astype(np.int64)
        xs = x[near]
        weight = _smootherstep((offset[near] + half) / (2.0 * half))
        values[near] = (1.0 - weight) * tooth(b - 1, xs) + weight * tooth(b, xs)
    return values


def _taper(max_order: int, orders: np.ndarray) -> np.ndarray:
    """1 up to max_order // 2, raised cosine down to 0 at max_order + 1, 0 beyond."""
    start = max_order // 2
    ramp = np.clip((orders - start) / (max_order + 1 - start), 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * ramp))


@dataclass(frozen=True, eq=False)
class GearErrorTable:
    """e, e', e'', e''' of a 2 pi periodic band-limited function on a fine grid; evaluates it.

    Build once per gear (:meth:`build`, or :meth:`from_samples` for any periodic function)
    and call with arrays of angles as often as needed; it holds no mutable state.

    Attributes
    ----------
    max_order : int
        Highest order (cycles per revolution) kept; orders above max_order // 2 are tapered.
    grid_points : int
        N, grid points over one revolution (h = 2 pi / N).
    amplitudes, phases : (max_order + 1,) ndarray
        The band-limited function is sum_n amplitudes[n] cos(n theta + phases[n]) (m, rad).
    table : (4, N + 2) ndarray
        Rows e, de/dtheta, d2e/dtheta2, d3e/dtheta3 (m, m/rad, m/rad^2, m/rad^3); column j
        at theta_j = 2 pi j / N, j = 0..N+1 (the last two repeat columns 0 and 1).
    """

    max_order: int
    grid_points: int
    amplitudes: np.ndarray = field(repr=False)
    phases: np.ndarray = field(repr=False)
    table: np.ndarray = field(repr=False)

    @classmethod
    def from_samples(cls, samples: np.ndarray, max_order: int) -> GearErrorTable:
        """Band-limit and tabulate a periodic function sampled at theta_j = 2 pi j / N.

        Parameters
        ----------
        samples : (N,) array_like
            f(theta_j), N even; N >= 8 (max_order + 1) so the interpolation keeps >= 8 points
            per period of the highest order.
        max_order : int
            Highest order kept (>= 1); spectrum tapered over (max_order // 2, max_order].
        """
        values = np.asarray(samples, dtype=np.float64)
        if values.ndim != 1:
            raise ValueError(f"samples must be one-dimensional, got shape {values.shape}")
        if not np.all(np.isfinite(values)):
            raise ValueError("samples must be finite")
        max_order = integer("max_order", max_order, 1)
        n = values.shape[0]
        if n % 2 or n < 8 * (max_order + 1):
            raise ValueError(
                f"grid_points (the number of samples) must be even and >= 8 (max_order + 1) = {8 * (max_order + 1)}, got {n}"
            )
        spectrum = np.fft.rfft(values)
        orders = np.arange(spectrum.shape[0], dtype=np.float64)
        spectrum *= _taper(max_order, orders)
        spectrum[max_order + 1 :] = 0.0
        table = np.empty((4, n + 2))
        for p in range(4):
            table[p, :n] = np.fft.irfft(spectrum * (1j * orders) ** p, n)
        table[:, n:] = table[:, :2]
        kept = spectrum[: max_order + 1] / n
        amplitudes = 2.0 * np.abs(kept)
        amplitudes[0] = kept[0].real
        phases = np.angle(kept)
        phases[0] = 0.0
        return cls(max_order=max_order, grid_points=n, amplitudes=amplitudes, phases=phases, table=table)

    @classmethod
    def build(
        cls, errors: GearErrors, teeth: int, *, max_order: int | None = None, grid_points: int | None = None
    ) -> GearErrorTable:
        """The table of the gear's manufacturing transmission error (module docstring).

        Parameters
        ----------
        errors : GearErrors
        teeth : int
            Number of teeth Z >= 2.
        max_order : int, optional
            Highest order kept; default 4 Z (four mesh harmonics).
        grid_points : int, optional
            N; default the larger of 2^14 and the power of two >= 32 (max_order + 1).
        """
        teeth = integer("teeth", teeth, 2)
        max_order = 4 * teeth if max_order is None else integer("max_order", max_order, 1)
        if grid_points is None:
            grid_points = max(DEFAULT_GRID_POINTS, 1 << math.ceil(math.log2(32 * (max_order + 1))))
        n = integer("grid_points", grid_points, 2)
        theta = np.arange(n) * (2.0 * np.pi / n)
        samples = mesh_error_samples(errors, teeth, n) + errors.runout * np.cos(theta + errors.runout_phase)
        return cls.from_samples(samples, max_order)

    def __call__(self, angle: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """e, de/dtheta, d2e/dtheta2 at ``angle`` (rad, any real values), each angle's shape.

        Cubic Hermite interpolation of each of e, e', e'' from its grid values and those of
        its derivative: exact for cubics, error <= h^4/384 max|f''''| (h = 2 pi / N).
        """
        theta = np.asarray(angle, dtype=np.float64)
        shape = theta.shape
        theta = theta.ravel()
        if not np.all(np.isfinite(theta)):
            raise ValueError("angle must be finite")
        out = np.empty((3, theta.shape[0]))
        # chunks that keep the temporaries in cache (and spare page faults on large arrays)
        for start in range(0, theta.shape[0], _CHUNK):
            self._evaluate(theta[start : start + _CHUNK], out[:, start : start + _CHUNK])
        return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)

    def _evaluate(self, theta: np.ndarray, out: np.ndarray) -> None:
        n = self.grid_points
        u = theta * (n / (2.0 * np.pi))
        cell = np.floor(u)
        t = u - cell
        index = cell.astype(np.int64)
        if n & (n - 1) == 0:
            index &= n - 1  # two's complement: the periodic index of negative cells too
        else:
            index %= n
        above = index + 1
        step = 2.0 * np.pi / n
        t2 = t * t
        tm1 = t - 1.0
        # Hermite basis: f(t) = f0 + w01 (f1 - f0) + w10 f0' + w11 f1'
        w01 = t2 * (3.0 - 2.0 * t)
        w10 = (step * t) * (tm1 * tm1)
        w11 = (step * t2) * tm1
        lo = [row.take(index) for row in self.table]
        hi = [row.take(above) for row in self.table]
        for p in range(3):
            value = out[p]
            np.subtract(hi[p], lo[p], out=value)
            value *= w01
            value += lo[p]
            value += w10 * lo[p + 1]
            value += w11 * hi[p + 1]


def gear_transmission_error(
    errors: GearErrors, teeth: int, angle: np.ndarray | float, *, max_order: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Manufacturing transmission error of one gear and its angle derivatives.

    e(theta) = e_r cos(theta + phi_r) + sum_k w_k(x) [cos(alpha) P_k + a_k s_k(x)], band-limited
    to orders <= max_order (module docstring). Builds a :class:`GearErrorTable`; build it once
    and call it instead when evaluating the same gear repeatedly.

    Parameters
    ----------
    errors : GearErrors
    teeth : int
        Number of teeth Z >= 2.
    angle : array_like
        The gear's rotation angle theta, rad: any real values (unwrapped, non-uniform).
    max_order : int, optional
        Highest order kept; default 4 Z.

    Returns
    -------
    e, de_dtheta, d2e_dtheta2 : ndarray, each of angle's shape
        m, m/rad, m/rad^2 along the line of action.

    Examples
    --------
    A gear with 5 um eccentricity only: e = e_r cos(theta + phi_r).

    >>> import numpy as np
    >>> errors = GearErrors(runout=5e-6, runout_phase=0.3)
    >>> e, de, d2e = gear_transmission_error(errors, 16, np.array([0.0, np.pi / 2]))
    >>> np.allclose(e, 5e-6 * np.cos(np.array([0.0, np.pi / 2]) + 0.3), rtol=0, atol=1e-15)
    True
    >>> round(float(d2e[0] / e[0]), 9)  # e'' = -e for a once-per-revolution cosine
    -1.0
    """
    return GearErrorTable.build(errors, teeth, max_order=max_order)(angle)


def _round_iso(value_um: float) -> float:
    """ISO 1328-1:2013 5.2.3 rounding: > 10 um to 1 um, 5..10 um to 0.5 um, < 5 um to 0.1 um."""
    step = 1.0 if value_um > 10.0 else 0.5 if value_um >= 5.0 else 0.1
    return math.floor(value_um / step + 0.5) * step  # half up, not Python's half to even


def iso1328_tolerances(
    grade: int, module: float, reference_diameter: float, *, rounded: bool = False
) -> dict[str, float]:
    """Flank tolerances of ISO 1328-1:2013 for a spur gear of tolerance class ``grade``, m.

    Class 5 values (d, m_n in mm, tolerances in um), class A = class 5 times sqrt(2)^(A - 5)
    (clause 5.2.2); formula numbers of ISO 1328-1:2013, 5.3:

        f_pT      = 0.001 d + 0.4 m_n + 5                        single pitch       (5)
        F_pT      = 0.002 d + 0.55 sqrt(d) + 0.7 m_n + 12        total cumulative   (6)
        f_HalphaT = 0.4 m_n + 0.001 d + 4                        profile slope      (7)
        f_falphaT = 0.55 m_n + 5                                 profile form       (8)
        F_alphaT  = sqrt(f_HalphaT^2 + f_falphaT^2)              total profile      (9)
        F_rT      = 0.9 F_pT                                     run-out (Annex E, informative)

    Source: the formulas as written out, with these formula numbers, in several independent
    public implementations of ISO 1328-1:2013 found through the search tool (not the
    standard's own text, which is not public); the scope ranges are from the standard's
    published abstract (BS ISO 1328-1:2013). The run-out relation of ISO 1328-2:1997 (recalled,
    not found) was F_r = 0.8 F_p with the 1995 F_p formula. See docs/manufacturing.md.

    Parameters
    ----------
    grade : int
        Flank tolerance class A, 1 (finest) .. 11.
    module : float
        Normal module m_n, m (0.5 mm .. 70 mm).
    reference_diameter : float
        Reference diameter d, m (5 mm .. 15 m).
    rounded : bool
        Round as ISO 1328-1:2013 5.2.3 (> 10 um to 1 um, 5..10 um to 0.5 um, < 5 um to
        0.1 um; recalled from public implementations, not verified against the text). Default
        False: the unrounded formula values, which scale exactly by sqrt(2) per class.

    Returns
    -------
    dict
        ``f_pT``, ``F_pT``, ``f_HalphaT``, ``f_falphaT``, ``F_alphaT``, ``F_rT`` in metres.
    """
    if isinstance(grade, bool) or not isinstance(grade, (int, np.integer)) or grade not in ISO_GRADES:
        raise ValueError(f"grade must be an ISO 1328-1:2013 flank tolerance class 1..11, got {grade!r}")
    finite("module", module, strict=True)
    finite("reference_diameter", reference_diameter, strict=True)
    m = module * 1e3
    d = reference_diameter * 1e3
    if not _ISO_MODULE_MM[0] <= m <= _ISO_MODULE_MM[1]:
        raise ValueError(f"module must be within 0.5..70 mm (ISO 1328-1:2013 scope), got {module!r} m")
    if not _ISO_DIAMETER_MM[0] <= d <= _ISO_DIAMETER_MM[1]:
        raise ValueError(
            f"reference_diameter must be within 5..15000 mm (ISO 1328-1:2013 scope), got {reference_diameter!r} m"
        )
    step = math.sqrt(2.0) ** (int(grade) - 5)
    slope = (0.4 * m + 0.001 * d + 4.0) * step
    form = (0.55 * m + 5.0) * step
    cumulative = (0.002 * d + 0.55 * math.sqrt(d) + 0.7 * m + 12.0) * step
    values_um = {
        "f_pT": (0.001 * d + 0.4 * m + 5.0) * step,
        "F_pT": cumulative,
        "f_HalphaT": slope,
        "f_falphaT": form,
        "F_alphaT": math.hypot(slope, form),
        "F_rT": 0.9 * cumulative,
    }
    if rounded:
        values_um = {key: _round_iso(value) for key, value in values_um.items()}
    return {key: value * 1e-6 for key, value in values_um.items()}


def default_runout_phase(seed: int) -> float:
    """The run-out phase of the gear instance ``seed`` when none is given: uniform in
    [0, 2 pi) rad, from its own stream ``default_rng([seed, 1])`` (the pitch and profile
    errors draw from ``default_rng(seed)``)."""
    return float(np.random.default_rng([integer("seed", seed, 0), 1]).uniform(0.0, 2.0 * np.pi))


def iso_grade_errors(
    grade: int,
    module: float,
    reference_diameter: float,
    seed: int,
    *,
    coverage: float = 3.0,
    runout_fraction: float = 1.0 / 3.0,
    runout_phase: float | None = None,
    profile: bool = True,
    pressure_angle: float = math.radians(20.0),
    contact_ratio: float = 1.5,
) -> GearErrors:
    """Errors of a gear made to ISO 1328-1:2013 class ``grade`` (unrounded tolerances).

    Conventions (docs/manufacturing.md):

    * pitch_deviation_rms = f_pT / coverage. With coverage 3 (tolerance = 3 sigma) an
      independent normal f_p,i stays within f_pT with probability 0.997; with the closure and
      the exact rms of :func:`pitch_deviations`, all 16 teeth of the simulator's gear do for
      99 % of the seeds, and the cumulative range F_p stays below F_pT for all of them (median
      0.46 F_pT): a gear from a process capable of the class, not one at its limits.
    * profile_deviation_rms = f_falphaT / coverage (0 when ``profile`` is False); a_k is the
      profile form deviation of tooth k.
    * runout = runout_fraction F_rT / 2 (F_r = 2 e_r). runout_fraction = 1: a gear at its
      run-out limit. Default 1/3, a typical gear: an eccentricity from a two-dimensional normal
      centre offset is Rayleigh distributed; with F_rT / 2 its 99.7 % quantile (the coverage
      of 3 sigma), the median is 0.34 and the mean 0.36 of the limit.

    Parameters
    ----------
    grade : int
        Flank tolerance class 1..11.
    module, reference_diameter : float
        m_n and d, m.
    seed : int
        The gear instance's random stream (pitch, profile; the phase from another stream).
    coverage : float
        Tolerance / rms of the per-tooth deviations (> 0).
    runout_fraction : float
        Eccentricity as a fraction of its limit F_rT / 2 (>= 0).
    runout_phase : float, optional
        rad; default drawn uniformly in [0, 2 pi) from ``default_rng([seed, 1])``.
    profile : bool
        Include per-tooth profile form errors.
    pressure_angle, contact_ratio : float
        As in :class:`GearErrors`.
    """
    positive("coverage", coverage, strict=True)
    non_negative("runout_fraction", runout_fraction, strict=True)
    seed = integer("seed", seed, 0)
    tolerances = iso1328_tolerances(grade, module, reference_diameter)
    if runout_phase is None:
        runout_phase = default_runout_phase(seed)
    return GearErrors(
        runout=runout_fraction * tolerances["F_rT"] / 2.0,
        runout_phase=runout_phase,
        pitch_deviation_rms=tolerances["f_pT"] / coverage,
        profile_deviation_rms=tolerances["f_falphaT"] / coverage if profile else 0.0,
        seed=seed,
        pressure_angle=pressure_angle,
        contact_ratio=contact_ratio,
    )
