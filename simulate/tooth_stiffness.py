"""Mesh stiffness of a spur gear pair by the potential-energy method, with a tooth root crack.

Each tooth is a non-uniform cantilever on the gear body, loaded at the contact point by the
unit normal force F = 1 N along the line of action. The elastic energy stored per unit force
squared gives the compliances (Yang & Lin 1987; Tian 2004; Wu, Zuo & Parey 2008), and the
stiffness of one engaged tooth pair is the series combination

    1 / k_pair = 1/k_h + sum over both gears of (1/k_b + 1/k_s + 1/k_a + 1/k_f)

with the Hertzian contact stiffness k_h, the bending, shear and axial-compressive stiffness
of the tooth k_b, k_s, k_a, and the fillet-foundation (gear body) stiffness k_f of Sainsot,
Velex & Duverger (2004). The mesh stiffness is the sum of k_pair over the pairs in contact.

Tooth coordinates (Tian 2004; Wu et al. 2008)
---------------------------------------------
A point of the involute flank is labelled by the angle alpha: with R_b the base radius and
alpha_2 = pi/(2 Z) + inv(alpha_0) the half tooth angle on the base circle, the point lies at

    x(alpha) = R_b [cos(alpha) - (alpha_2 - alpha) sin(alpha)]    along the tooth centre line
    h(alpha) = R_b [(alpha_2 - alpha) cos(alpha) + sin(alpha)]    from the centre line

(so that the roll angle there is tan(phi) = alpha_2 - alpha), alpha = alpha_2 at the base
circle. The contact point is alpha = -alpha_1, with alpha_1 the angle between the line of
action and the normal to the centre line; the force splits into F_b = F cos(alpha_1)
(bending, shear) and F_a = F sin(alpha_1) (axial compression). With dx = R_b (alpha_2 -
alpha) cos(alpha) d(alpha), the bending moment M = F R_b m(alpha),

    m(alpha) = 1 + cos(alpha_1) [(alpha_2 - alpha) sin(alpha) - cos(alpha)],

a section of full height H = R_b eta(alpha) (area A = H L, moment I = H^3 L / 12) and
G = E / (2 (1 + nu)), the energies U_b = int M^2/(2 E I) dx, U_s = int 1.2 F_b^2/(2 G A) dx and
U_a = int F_a^2/(2 E A) dx give (R_b cancels)

    1/k_b = 1/(E L) int 12 m^2 (alpha_2 - alpha) cos(alpha) / eta^3          d(alpha)
    1/k_s = 1/(E L) int 2.4 (1 + nu) cos^2(alpha_1) (alpha_2 - alpha) cos(alpha) / eta  d(alpha)
    1/k_a = 1/(E L) int sin^2(alpha_1) (alpha_2 - alpha) cos(alpha) / eta     d(alpha)

from alpha = -alpha_1 to the start of the involute. For a healthy tooth eta = 2 h / R_b, which
gives the published forms of Tian (2004) and Wu et al. (2008), e.g.
1/k_b = int 3 m^2 (alpha_2 - alpha) cos(alpha) / (2 E L [sin(alpha) + (alpha_2 - alpha)
cos(alpha)]^3) d(alpha). The Hertzian stiffness of Yang & Lin (1987) is k_h = pi E L /
(4 (1 - nu^2)), constant along the path of contact.

When the root circle lies inside the base circle (fewer than about 42 teeth at 20 degrees),
the tooth between the root circle and the base circle is taken as the straight extension of
half-thickness R_b sin(alpha_2) (Chen & Shao 2011), integrated in closed form. When it lies
outside, the integration stops where the involute meets the root circle,
alpha_5 = alpha_2 - sqrt((R_f / R_b)^2 - 1).

The crack (Tian 2004; Wu et al. 2008)
-------------------------------------
A straight crack of depth q starts at the root of the tooth (where the flank meets the root
circle, half-thickness h_root = R_b sin(alpha_2) in Tian's base-circle approximation) and runs
into the tooth at the angle nu to the centre line; its tip lies at the distance

    h_q = h_root - q sin(nu)

from the centre line, on the cracked side. The material between the crack, the line through
the crack tip parallel to the centre line and the cracked flank carries no stress: a section
whose half-thickness h exceeds h_q has the height h_q + h instead of 2 h (I = (h_q + h)^3 L /
12, A = (h_q + h) L), a section with h < h_q (near the tip) is intact. The two regions meet
at alpha_g, where h(alpha_g) = h_q; the integrals are split there ("the contact point below
or above alpha_g", the two integration cases of Wu et al. 2008 and Chen & Shao 2011). The
crack is limited to h_q >= 0 (it does not cross the centre line: q <= h_root / sin(nu)); the
crack-through-the-centre-line case of those papers is not implemented. The crack is taken
not to change k_h nor the foundation k_f (as in those papers).

Units: SI throughout (m, rad, Pa, N/m). Pure library (numpy only), no file I/O, no global
mutable state; the Gauss-Legendre nodes are read-only module constants.

References
----------
* D.C.H. Yang, J.Y. Lin, "Hertzian damping, tooth friction and bending elasticity in gear
  impact dynamics", J. Mech. Trans. Autom. Des. 109 (1987) 189-196 (potential energy, k_h).
* X. Tian, "Dynamic simulation for system response of gearbox including localized gear
  faults", MSc thesis, University of Alberta, 2004 (k_b, k_s, k_a of the involute tooth; the
  straight root crack and its limiting line; alpha_1 as a function of the rotation).
* S. Wu, M.J. Zuo, A. Parey, "Simulation of spur gear dynamics and estimation of fault
  growth", J. Sound Vib. 317 (2008) 608-624 (the same model; crack angle nu = 45 degrees).
* Z. Chen, Y. Shao, Eng. Fail. Anal. 18 (2011) 2149-2164 (cracked-tooth mesh stiffness with
  the root circle below / above the base circle, the straight root part; the contact above
  or below alpha_g). The brief names it "Analytical mesh stiffness calculation of spur gear
  pairs with tooth root crack"; recalled title: "Dynamic simulation of spur gear with tooth
  root crack propagating along tooth width and crack depth" (not verified).
* H. Ma, R. Song, X. Pang, B. Wen, "Time-varying mesh stiffness calculation of cracked spur
  gears", Eng. Fail. Anal. 44 (2014) 179-194 (theta_f of the rack's round tip).
* P. Sainsot, P. Velex, O. Duverger, "Contribution of gear body to tooth deflections - a
  new bidimensional analytical formula", J. Mech. Des. 126 (2004) 748-752 (k_f; the
  coefficients of the polynomials L*, M*, P*, Q*).

See ``docs/crack-stiffness.md`` for how each formula was recovered and checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gearcm.checks import finite, non_negative, positive

from .params import GearPairPhysical, ToothCrack

__all__ = [
    "DEFAULT_CRACK_ANGLE",
    "DEFAULT_FACE_WIDTH",
    "SpurGearGeometry",
    "ToothRootCrack",
    "contact_ratio",
    "crack_stiffness_factor",
    "depth_crack",
    "equivalent_severity",
    "fillet_foundation_stiffness",
    "geometry_from_base_radius",
    "hertzian_stiffness",
    "mesh_stiffness_curve",
    "pair_stiffness",
    "path_of_contact_length",
    "single_tooth_stiffness",
]

DEFAULT_FACE_WIDTH = 0.020  # m; the simulator's gear pair has none, the factor does not depend on it
DEFAULT_CRACK_ANGLE = math.radians(45.0)  # rad; Tian (2004) and Wu et al. (2008)
DEFAULT_POINTS = 3600  # samples per revolution (0.1 degree)

# Gauss-Legendre rule on [-1, 1]; every integrand below is smooth on each piece (the crack
# kink at alpha_g is a piece boundary), so 48 nodes are exact to rounding (tests: 1e-9).
_GL_ORDER = 48
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(_GL_ORDER)
_GL_NODES.setflags(write=False)
_GL_WEIGHTS.setflags(write=False)

# Sainsot, Velex & Duverger (2004), Table: X* = A/theta_f^2 + B h_fi^2 + C h_fi/theta_f + D/theta_f + E h_fi + F
_SAINSOT = {
    "L": (-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045),
    "M": (60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086),
    "P": (-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236),
    "Q": (-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904),
}

_GEARS = ("driving", "driven")


def _involute(angle: float) -> float:
    return math.tan(angle) - angle


def _half_height(alpha: np.ndarray | float, alpha2: float) -> np.ndarray:
    """h(alpha) / R_b = (alpha_2 - alpha) cos(alpha) + sin(alpha), the flank's distance from the centre line."""
    alpha = np.asarray(alpha, dtype=np.float64)
    return (alpha2 - alpha) * np.cos(alpha) + np.sin(alpha)


@dataclass(frozen=True)
class SpurGearGeometry:
    """A standard full-depth involute spur gear (no profile shift), SI units.

    Parameters
    ----------
    teeth : int
        Number of teeth Z (>= 6, and the tip must not be pointed).
    module : float
        Module m (m).
    pressure_angle : float
        Pressure angle alpha_0 (rad), default 20 degrees.
    face_width : float
        Face width L (m), default :data:`DEFAULT_FACE_WIDTH` (20 mm). Every compliance is
        proportional to 1 / L, so the crack factor of a pair of equal widths does not depend
        on it.
    young_modulus : float
        E (Pa), default 2.068e11 (Tian 2004; Wu et al. 2008).
    poisson_ratio : float
        nu, default 0.3.
    addendum_coefficient, dedendum_coefficient : float
        h_a* and h_f* (addendum h_a* m, dedendum h_f* m), default 1 and 1.25.
    bore_radius : float or None
        Radius of the shaft bore (m), for the fillet-foundation stiffness (Sainsot et al.
        2004, through h_fi = R_f / bore). None takes half the root radius (h_fi = 2).

    Notes
    -----
    Derived (properties): pitch radius r_p = m Z / 2, base radius R_b = r_p cos(alpha_0),
    addendum radius R_a = r_p + h_a* m, root radius R_f = r_p - h_f* m, the half tooth angle
    on the base circle alpha_2 = pi / (2 Z) + inv(alpha_0), base pitch p_b = pi m
    cos(alpha_0), the fillet half angle theta_f (Sainsot et al. 2004) for a full-round rack
    tip of radius rho* m, rho* = (h_f* - h_a*) / (1 - sin(alpha_0)).
    """

    teeth: int
    module: float
    pressure_angle: float = math.radians(20.0)
    face_width: float = DEFAULT_FACE_WIDTH
    young_modulus: float = 2.068e11
    poisson_ratio: float = 0.3
    addendum_coefficient: float = 1.0
    dedendum_coefficient: float = 1.25
    bore_radius: float | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.teeth, (int, np.integer)) and not isinstance(self.teeth, bool) and self.teeth >= 6):
            raise ValueError(f"teeth must be an integer >= 6, got {self.teeth!r}")
        positive("module", self.module, strict=True)
        positive("face_width", self.face_width, strict=True)
        positive("young_modulus", self.young_modulus, strict=True)
        positive("addendum_coefficient", self.addendum_coefficient, strict=True)
        if not (math.isfinite(self.pressure_angle) and math.radians(5.0) <= self.pressure_angle <= math.radians(35.0)):
            raise ValueError(f"pressure_angle must be in [5, 35] degrees (given in rad), got {self.pressure_angle!r}")
        if not (math.isfinite(self.poisson_ratio) and 0.0 <= self.poisson_ratio < 0.5):
            raise ValueError(f"poisson_ratio must be in [0, 0.5), got {self.poisson_ratio!r}")
        if not (math.isfinite(self.dedendum_coefficient) and self.dedendum_coefficient > self.addendum_coefficient):
            raise ValueError(
                f"dedendum_coefficient must exceed addendum_coefficient ({self.addendum_coefficient}) "
                f"to leave a root clearance, got {self.dedendum_coefficient!r}"
            )
        if self.root_radius <= 0.0:
            raise ValueError(f"teeth: {self.teeth} teeth leave no root circle (dedendum {self.dedendum_coefficient} m)")
        if self.bore_radius is not None:
            positive("bore_radius", self.bore_radius, strict=True)
            if self.bore_radius >= self.root_radius:
                raise ValueError(
                    f"bore_radius must be smaller than the root radius {self.root_radius:.6g} m, got {self.bore_radius!r}"
                )
        if float(_half_height(self.tip_alpha, self.half_tooth_angle)) <= 0.0:
            raise ValueError(f"teeth: the tooth tip is pointed with {self.teeth} teeth at this addendum")
        if self.tip_alpha >= self.root_alpha:
            raise ValueError(f"teeth: no involute flank between the root and the tip circle with {self.teeth} teeth")

    @property
    def pitch_radius(self) -> float:
        """r_p = m Z / 2 (m)."""
        return 0.5 * self.module * self.teeth

    @property
    def base_radius(self) -> float:
        """R_b = r_p cos(alpha_0) (m)."""
        return self.pitch_radius * math.cos(self.pressure_angle)

    @property
    def addendum_radius(self) -> float:
        """R_a = r_p + h_a* m (m)."""
        return self.pitch_radius + self.addendum_coefficient * self.module

    @property
    def root_radius(self) -> float:
        """R_f = r_p - h_f* m (m)."""
        return self.pitch_radius - self.dedendum_coefficient * self.module

    @property
    def base_pitch(self) -> float:
        """p_b = pi m cos(alpha_0) (m), the spacing of the teeth along the line of action."""
        return math.pi * self.module * math.cos(self.pressure_angle)

    @property
    def half_tooth_angle(self) -> float:
        """alpha_2 = pi / (2 Z) + inv(alpha_0) (rad), half the tooth's angle on the base circle."""
        return math.pi / (2.0 * self.teeth) + _involute(self.pressure_angle)

    @property
    def form_roll(self) -> float:
        """Roll angle tan(phi) where the involute starts: 0 (base circle) or sqrt((R_f/R_b)^2 - 1)."""
        ratio = self.root_radius / self.base_radius
        return math.sqrt(ratio * ratio - 1.0) if ratio > 1.0 else 0.0

    @property
    def tip_roll(self) -> float:
        """Roll angle tan(phi_a) = sqrt(R_a^2 - R_b^2) / R_b at the tip circle."""
        return math.sqrt(self.addendum_radius**2 - self.base_radius**2) / self.base_radius

    @property
    def root_alpha(self) -> float:
        """alpha where the involute integration ends: alpha_2 - form_roll (rad)."""
        return self.half_tooth_angle - self.form_roll

    @property
    def tip_alpha(self) -> float:
        """alpha of the tooth tip: alpha_2 - tip_roll (rad)."""
        return self.half_tooth_angle - self.tip_roll

    @property
    def root_half_thickness(self) -> float:
        """Half-thickness of the tooth at the root, h_root (m): R_b sin(alpha_2) or h(alpha_5)."""
        if self.root_radius < self.base_radius:
            return self.base_radius * math.sin(self.half_tooth_angle)
        return self.base_radius * float(_half_height(self.root_alpha, self.half_tooth_angle))

    @property
    def fillet_half_angle(self) -> float:
        """theta_f (rad): half the angle of the tooth's root on the root circle (Sainsot et al. 2004)."""
        rho = (self.dedendum_coefficient - self.addendum_coefficient) / (1.0 - math.sin(self.pressure_angle))
        return (
            math.pi / 2.0
            + 2.0 * math.tan(self.pressure_angle) * (self.addendum_coefficient - rho)
            + 2.0 * rho / math.cos(self.pressure_angle)
        ) / self.teeth

    @property
    def hub_radius(self) -> float:
        """The bore radius used by the fillet-foundation term (m)."""
        return self.bore_radius if self.bore_radius is not None else 0.5 * self.root_radius

    def max_crack_depth(self, angle: float = DEFAULT_CRACK_ANGLE) -> float:
        """Deepest crack of the model, h_root / sin(nu) (m): its tip reaches the centre line."""
        return self.root_half_thickness / math.sin(angle)


@dataclass(frozen=True)
class ToothRootCrack:
    """A straight root crack of one tooth (Tian 2004; Wu et al. 2008).

    Parameters
    ----------
    depth : float
        Crack depth q (m), measured along the crack from the root of the flank; 0 is healthy.
        At most h_root / sin(nu) (:meth:`SpurGearGeometry.max_crack_depth`).
    angle : float
        nu (rad), the angle between the crack and the tooth centre line, in (0, pi/2];
        default 45 degrees, the common choice.
    gear : str
        "driving" (the pinion, default) or "driven": which gear of the pair has the crack.
    """

    depth: float
    angle: float = DEFAULT_CRACK_ANGLE
    gear: str = "driving"

    def __post_init__(self) -> None:
        non_negative("depth", self.depth, strict=True, unit="m")
        if not 0.0 < finite("angle", self.angle, strict=True) <= math.pi / 2:
            raise ValueError(f"angle must be in (0, pi/2] rad, got {self.angle!r}")
        if self.gear not in _GEARS:
            raise ValueError(f"gear must be 'driving' or 'driven', got {self.gear!r}")

    def tip_offset(self, geometry: SpurGearGeometry) -> float:
        """h_q = h_root - q sin(nu) (m), the crack tip's distance from the centre line.

        Raises
        ------
        ValueError
            If the crack crosses the centre line (h_q < 0), naming ``depth``.
        """
        offset = geometry.root_half_thickness - self.depth * math.sin(self.angle)
        if offset < 0.0:
            raise ValueError(
                f"depth {self.depth!r} m crosses the tooth centre line (at most "
                f"{geometry.max_crack_depth(self.angle):.6g} m at this angle); deeper cracks are not modelled"
            )
        return offset


def geometry_from_base_radius(
    base_radius: float,
    teeth: int,
    face_width: float = DEFAULT_FACE_WIDTH,
    pressure_angle: float = math.radians(20.0),
    *,
    young_modulus: float = 2.068e11,
    poisson_ratio: float = 0.3,
    bore_radius: float | None = None,
) -> SpurGearGeometry:
    """A standard gear of the given base radius: module m = 2 R_b / (Z cos(alpha_0)).

    Parameters
    ----------
    base_radius : float
        R_b (m); the simulator's pair has 0.05 m with 16 teeth (m = 6.651 mm).
    teeth : int
        Z.
    face_width, pressure_angle, young_modulus, poisson_ratio, bore_radius
        As :class:`SpurGearGeometry`.

    Returns
    -------
    SpurGearGeometry
    """
    positive("base_radius", base_radius, strict=True)
    if not (isinstance(teeth, (int, np.integer)) and not isinstance(teeth, bool) and teeth >= 6):
        raise ValueError(f"teeth must be an integer >= 6, got {teeth!r}")
    if not (math.isfinite(pressure_angle) and 0.0 < pressure_angle < math.pi / 2):
        raise ValueError(f"pressure_angle must be in (0, pi/2) rad, got {pressure_angle!r}")
    module = 2.0 * base_radius / (teeth * math.cos(pressure_angle))
    return SpurGearGeometry(
        teeth=int(teeth),
        module=module,
        pressure_angle=pressure_angle,
        face_width=face_width,
        young_modulus=young_modulus,
        poisson_ratio=poisson_ratio,
        bore_radius=bore_radius,
    )


def _check_alpha1(geometry: SpurGearGeometry, alpha1: np.ndarray) -> None:
    # The contact point alpha = -alpha_1 must lie on the involute, between the tip and the form circle.
    tolerance = 1e-9
    if not np.all(np.isfinite(alpha1)):
        raise ValueError("alpha1 must be finite")
    if alpha1.size and (
        np.min(-alpha1) < geometry.tip_alpha - tolerance or np.max(-alpha1) > geometry.root_alpha + tolerance
    ):
        raise ValueError(
            f"alpha1 must put the contact on the involute flank, -alpha1 in "
            f"[{geometry.tip_alpha:.6g}, {geometry.root_alpha:.6g}] rad; got alpha1 in "
            f"[{np.min(alpha1):.6g}, {np.max(alpha1):.6g}]"
        )


def _piece(
    alpha1: np.ndarray, lower: np.ndarray, upper: np.ndarray, alpha2: float, nu: float, offset: float | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """E L times the three compliances from alpha = lower to upper (arrays of shape (n,)).

    offset None: intact section, eta = 2 h/R_b; else the cracked section eta = h/R_b + offset.
    """
    half = 0.5 * (upper - lower)[:, None]
    alpha = 0.5 * (upper + lower)[:, None] + half * _GL_NODES
    weight = half * _GL_WEIGHTS
    a1 = alpha1[:, None]
    height = _half_height(alpha, alpha2)
    eta = 2.0 * height if offset is None else height + offset
    arm = (alpha2 - alpha) * np.cos(alpha)  # dx / (R_b d alpha)
    moment = 1.0 + np.cos(a1) * ((alpha2 - alpha) * np.sin(alpha) - np.cos(alpha))  # M / (F R_b)
    bending = np.sum(weight * 12.0 * moment**2 * arm / eta**3, axis=1)
    shear = np.sum(weight * 2.4 * (1.0 + nu) * np.cos(a1) ** 2 * arm / eta, axis=1)
    axial = np.sum(weight * np.sin(a1) ** 2 * arm / eta, axis=1)
    return bending, shear, axial


def _straight_part(
    geometry: SpurGearGeometry, alpha1: np.ndarray, offset: float | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """E L times the compliances of the straight tooth between the root and the base circle (Chen & Shao).

    A rectangle of half-height R_b sin(alpha_2), from x_r = R_f cos(alpha_3) (alpha_3 =
    arcsin(R_b sin(alpha_2) / R_f)) to x_b = R_b cos(alpha_2); the moment is linear in x, so
    int M^2 dx = (M_r^3 - M_b^3) / (3 F_b) exactly.
    """
    rb, rf, a2 = geometry.base_radius, geometry.root_radius, geometry.half_tooth_angle
    a3 = math.asin(rb * math.sin(a2) / rf)
    length = (rb * math.cos(a2) - rf * math.cos(a3)) / rb  # d_1 / R_b
    eta = 2.0 * math.sin(a2) if offset is None else math.sin(a2) + offset
    cos1 = np.cos(alpha1)
    moment_base = 1.0 - cos1 * math.cos(a2)
    moment_root = 1.0 - (rf / rb) * cos1 * math.cos(a3)
    bending = 4.0 * (moment_root**3 - moment_base**3) / (cos1 * eta**3)
    shear = 2.4 * (1.0 + geometry.poisson_ratio) * cos1**2 * length / eta
    axial = np.sin(alpha1) ** 2 * length / eta
    return bending, shear, axial


def _crack_split(geometry: SpurGearGeometry, offset: float) -> float:
    """alpha_g: where h(alpha)/R_b = offset above the root (h increases with alpha for alpha <= 0).

    Sections with alpha >= alpha_g are cracked; the tip alpha if the whole flank is.
    """
    a2 = geometry.half_tooth_angle
    low, high = geometry.tip_alpha, min(0.0, geometry.root_alpha)
    if float(_half_height(low, a2)) >= offset:
        return low
    for _ in range(200):  # bisection of a monotone function: 2^-200 of the bracket
        middle = 0.5 * (low + high)
        if middle in (low, high):
            break
        if float(_half_height(middle, a2)) < offset:
            low = middle
        else:
            high = middle
    return high


def _tooth_compliances(
    geometry: SpurGearGeometry, alpha1: np.ndarray, crack: ToothRootCrack | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """1/k_b, 1/k_s, 1/k_a (m/N) of one tooth at contact angles alpha1, shape (n,)."""
    a2, nu = geometry.half_tooth_angle, geometry.poisson_ratio
    lower = -alpha1
    upper = np.full_like(alpha1, geometry.root_alpha)
    straight = geometry.root_radius < geometry.base_radius
    if crack is None or crack.depth == 0.0:
        parts = [_piece(alpha1, lower, upper, a2, nu, None)]
        if straight:
            parts.append(_straight_part(geometry, alpha1, None))
    else:
        offset = crack.tip_offset(geometry) / geometry.base_radius
        split = np.maximum(_crack_split(geometry, offset), lower)
        parts = [_piece(alpha1, lower, split, a2, nu, None), _piece(alpha1, split, upper, a2, nu, offset)]
        if straight:
            parts.append(_straight_part(geometry, alpha1, offset))
    scale = 1.0 / (geometry.young_modulus * geometry.face_width)
    bending = scale * sum(p[0] for p in parts)
    shear = scale * sum(p[1] for p in parts)
    axial = scale * sum(p[2] for p in parts)
    return np.asarray(bending), np.asarray(shear), np.asarray(axial)


def single_tooth_stiffness(
    geometry: SpurGearGeometry, alpha1: np.ndarray | float, crack: ToothRootCrack | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bending, shear and axial-compressive stiffness of one tooth, by Gauss-Legendre quadrature.

    Parameters
    ----------
    geometry : SpurGearGeometry
        The gear.
    alpha1 : array_like, shape (n,) or scalar
        Contact angle alpha_1 (rad): the angle between the line of action and the normal to
        the tooth centre line, alpha_1 = tan(phi) - alpha_2 for the contact point at pressure
        angle phi. -alpha_1 must lie between :attr:`SpurGearGeometry.tip_alpha` and
        :attr:`SpurGearGeometry.root_alpha`.
    crack : ToothRootCrack or None
        A root crack of this tooth (its ``gear`` field is not used here).

    Returns
    -------
    k_b, k_s, k_a : ndarray, shape of ``alpha1``
        Stiffness (N/m) in the direction of the line of action:
        1/k_b = int 12 m^2 (alpha_2 - alpha) cos(alpha) / (E L eta^3) d(alpha),
        1/k_s = int 2.4 (1 + nu) cos^2(alpha_1) (alpha_2 - alpha) cos(alpha) / (E L eta) d(alpha),
        1/k_a = int sin^2(alpha_1) (alpha_2 - alpha) cos(alpha) / (E L eta) d(alpha),
        alpha from -alpha_1 to the root (module docstring), plus the straight root part.

    Raises
    ------
    ValueError
        If alpha1 puts the contact off the involute, or the crack crosses the centre line.
    """
    values = np.asarray(alpha1, dtype=np.float64)
    flat = values.reshape(-1)
    _check_alpha1(geometry, flat)
    bending, shear, axial = _tooth_compliances(geometry, flat, crack)
    return (
        (1.0 / bending).reshape(values.shape),
        (1.0 / shear).reshape(values.shape),
        (1.0 / axial).reshape(values.shape),
    )


def fillet_foundation_stiffness(geometry: SpurGearGeometry, alpha1: np.ndarray | float) -> np.ndarray:
    """Stiffness of the gear body under the tooth, k_f (N/m), of Sainsot et al. (2004).

    1/k_f = cos^2(alpha_1) / (E L) [L* (u_f/S_f)^2 + M* (u_f/S_f) + P* (1 + Q* tan^2(alpha_1))]

    with S_f = 2 R_f theta_f the root's arc, u_f the distance from the root circle to the point
    where the line of action cuts the centre line, u_f = x_c - h_c tan(alpha_1) - R_f, and
    X* = A/theta_f^2 + B h_fi^2 + C h_fi/theta_f + D/theta_f + E h_fi + F (h_fi = R_f / bore)
    with Sainsot's coefficients. Their fit covers 1.4 <= h_fi <= 7 and 0.01 <= theta_f <= 0.12
    rad; gears of fewer than about 25 teeth have theta_f above that and use it extrapolated,
    as the later literature does.

    Parameters
    ----------
    geometry : SpurGearGeometry
    alpha1 : array_like, shape (n,) or scalar
        Contact angle (rad), as :func:`single_tooth_stiffness`.

    Returns
    -------
    ndarray, shape of ``alpha1``
    """
    values = np.asarray(alpha1, dtype=np.float64)
    _check_alpha1(geometry, values.reshape(-1))
    rb, rf, a2 = geometry.base_radius, geometry.root_radius, geometry.half_tooth_angle
    theta = geometry.fillet_half_angle
    ratio = rf / geometry.hub_radius
    coefficient = {
        key: a / theta**2 + b * ratio**2 + c * ratio / theta + d / theta + e * ratio + f
        for key, (a, b, c, d, e, f) in _SAINSOT.items()
    }
    x_contact = rb * (np.cos(values) + (values + a2) * np.sin(values))
    h_contact = rb * ((values + a2) * np.cos(values) - np.sin(values))
    u = (x_contact - h_contact * np.tan(values) - rf) / (2.0 * rf * theta)
    compliance = (
        np.cos(values) ** 2
        / (geometry.young_modulus * geometry.face_width)
        * (
            coefficient["L"] * u**2
            + coefficient["M"] * u
            + coefficient["P"] * (1.0 + coefficient["Q"] * np.tan(values) ** 2)
        )
    )
    return 1.0 / compliance


def hertzian_stiffness(pinion: SpurGearGeometry, gear: SpurGearGeometry) -> float:
    """Hertzian contact stiffness of a tooth pair, k_h (N/m), constant along the path (Yang & Lin 1987).

    k_h = pi E L / (4 (1 - nu^2)) for equal materials; in general
    1/k_h = 2 / (pi L) [(1 - nu_1^2)/E_1 + (1 - nu_2^2)/E_2], L the smaller face width.
    """
    width = min(pinion.face_width, gear.face_width)
    compliance = (
        2.0
        / (math.pi * width)
        * ((1.0 - pinion.poisson_ratio**2) / pinion.young_modulus + (1.0 - gear.poisson_ratio**2) / gear.young_modulus)
    )
    return 1.0 / compliance


@dataclass(frozen=True)
class _Path:
    """The path of contact of a pair, from where the pinion's flank meets the gear's tip."""

    length: float  # m along the line of action
    pinion_start_roll: float  # tan(phi) of the pinion's first contact point
    gear_start_roll: float  # tan(phi) of the gear's first contact point (its tip)


def _path(pinion: SpurGearGeometry, gear: SpurGearGeometry) -> _Path:
    if not math.isclose(pinion.module, gear.module, rel_tol=1e-12):
        raise ValueError(
            f"module: the pinion ({pinion.module!r} m) and the gear ({gear.module!r} m) must have the same"
        )
    if not math.isclose(pinion.pressure_angle, gear.pressure_angle, rel_tol=1e-12):
        raise ValueError(
            f"pressure_angle: the pinion ({pinion.pressure_angle!r}) and the gear ({gear.pressure_angle!r}) must have the same"
        )
    # Standard centre distance: the line of action between the base tangent points is a sin(alpha_0).
    between = (pinion.pitch_radius + gear.pitch_radius) * math.sin(pinion.pressure_angle)
    tip1 = pinion.base_radius * pinion.tip_roll
    tip2 = gear.base_radius * gear.tip_roll
    start1 = (between - tip2) / pinion.base_radius
    start2 = (between - tip1) / gear.base_radius  # the gear's last (lowest) contact point
    if start1 < pinion.form_roll:
        raise ValueError(
            f"teeth: the gear's tip meets the pinion below its involute (interference) with {pinion.teeth}/{gear.teeth} teeth"
        )
    if start2 < gear.form_roll:
        raise ValueError(
            f"teeth: the pinion's tip meets the gear below its involute (interference) with {pinion.teeth}/{gear.teeth} teeth"
        )
    length = tip1 + tip2 - between
    if length < pinion.base_pitch:
        raise ValueError(
            f"teeth: contact ratio {length / pinion.base_pitch:.4g} < 1 with {pinion.teeth}/{gear.teeth} teeth; "
            "the pair does not mesh continuously"
        )
    return _Path(length=length, pinion_start_roll=start1, gear_start_roll=gear.tip_roll)


def contact_ratio(pinion: SpurGearGeometry, gear: SpurGearGeometry) -> float:
    """Transverse contact ratio at the standard centre distance a = r_p1 + r_p2.

    epsilon = [sqrt(R_a1^2 - R_b1^2) + sqrt(R_a2^2 - R_b2^2) - a sin(alpha_0)] / (pi m cos(alpha_0)).
    """
    return _path(pinion, gear).length / pinion.base_pitch


def path_of_contact_length(pinion: SpurGearGeometry, gear: SpurGearGeometry) -> float:
    """Length of the path of contact along the line of action (m), epsilon p_b."""
    return _path(pinion, gear).length


def _pair_compliance(
    pinion: SpurGearGeometry,
    gear: SpurGearGeometry,
    path: _Path,
    travel: np.ndarray,
    crack: ToothRootCrack | None,
    fillet_foundation: bool,
) -> np.ndarray:
    alpha_pinion = path.pinion_start_roll + travel / pinion.base_radius - pinion.half_tooth_angle
    alpha_gear = path.gear_start_roll - travel / gear.base_radius - gear.half_tooth_angle
    compliance = np.full_like(travel, 1.0 / hertzian_stiffness(pinion, gear))
    for geometry, alpha1, which in ((pinion, alpha_pinion, "driving"), (gear, alpha_gear, "driven")):
        tooth_crack = crack if crack is not None and crack.gear == which else None
        bending, shear, axial = _tooth_compliances(geometry, alpha1, tooth_crack)
        compliance += bending + shear + axial
        if fillet_foundation:
            compliance += 1.0 / fillet_foundation_stiffness(geometry, alpha1)
    return compliance


def pair_stiffness(
    pinion: SpurGearGeometry,
    gear: SpurGearGeometry,
    travel: np.ndarray | float,
    crack: ToothRootCrack | None = None,
    *,
    fillet_foundation: bool = True,
) -> np.ndarray:
    """Stiffness of one engaged tooth pair along its path of contact (N/m).

    Parameters
    ----------
    pinion, gear : SpurGearGeometry
        The driving and the driven gear (same module and pressure angle).
    travel : array_like, shape (n,) or scalar
        Distance of the contact point along the line of action from the start of contact
        (where the gear's tip meets the pinion's flank), in [0, epsilon p_b] (m). The pinion's
        contact angle is alpha_1 = tan(phi_s1) + travel / R_b1 - alpha_2,1, the gear's
        alpha_1 = tan(phi_a2) - travel / R_b2 - alpha_2,2 (Tian 2004, with the rotation
        theta_1 = travel / R_b1).
    crack : ToothRootCrack or None
        A root crack of this pair's pinion tooth (``crack.gear == "driving"``) or gear tooth.
    fillet_foundation : bool
        Include k_f of both gears (default True); False is the model of Tian (2004) and Wu et
        al. (2008).

    Returns
    -------
    ndarray, shape of ``travel``
        1 / (1/k_h + sum over both teeth of 1/k_b + 1/k_s + 1/k_a [+ 1/k_f]).
    """
    path = _path(pinion, gear)
    values = np.asarray(travel, dtype=np.float64)
    flat = values.reshape(-1)
    if not np.all(np.isfinite(flat)) or (flat.size and (flat.min() < -1e-12 or flat.max() > path.length * (1 + 1e-12))):
        raise ValueError(f"travel must be in [0, {path.length:.6g}] m, the path of contact")
    flat = np.clip(flat, 0.0, path.length)
    return (1.0 / _pair_compliance(pinion, gear, path, flat, crack, fillet_foundation)).reshape(values.shape)


def _curves(
    pinion: SpurGearGeometry,
    gear: SpurGearGeometry,
    crack: ToothRootCrack | None,
    n_points: int,
    fillet_foundation: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(angle, healthy, cracked) over one revolution of the cracked gear (the pinion if none)."""
    if not (isinstance(n_points, (int, np.integer)) and not isinstance(n_points, bool) and n_points >= 16):
        raise ValueError(f"n_points must be an integer >= 16, got {n_points!r}")
    path = _path(pinion, gear)
    if crack is not None:
        crack.tip_offset(pinion if crack.gear == "driving" else gear)  # raises on a too deep crack
    rotating = gear if crack is not None and crack.gear == "driven" else pinion
    teeth, radius = rotating.teeth, rotating.base_radius
    sample = np.arange(n_points, dtype=np.int64)
    angle = sample * (2.0 * math.pi / n_points)
    rows, travels, tooth_of = [], [], []
    for tooth in range(teeth):
        # Tooth j of the rotating gear starts its contact at the angle 2 pi j / Z; the contact
        # point then moves R_b per radian along the line of action (for either gear). The
        # angle since that start, 2 pi ((i Z - j n) mod n Z) / (n Z), in integers: a sample on
        # the start counts as engaged whatever the rounding.
        since = np.mod(sample * teeth - tooth * n_points, n_points * teeth)
        travel = since * (2.0 * math.pi / (n_points * teeth)) * radius
        engaged = np.nonzero(travel < path.length)[0]
        rows.append(engaged)
        travels.append(travel[engaged])
        tooth_of.append(np.full(engaged.size, tooth))
    row = np.concatenate(rows)
    travel_all = np.concatenate(travels)
    owner = np.concatenate(tooth_of)
    healthy_pairs = 1.0 / _pair_compliance(pinion, gear, path, travel_all, None, fillet_foundation)
    healthy = np.bincount(row, weights=healthy_pairs, minlength=n_points)
    if crack is None or crack.depth == 0.0:
        return angle, healthy, healthy.copy()
    cracked_pairs = healthy_pairs.copy()
    first = owner == 0
    cracked_pairs[first] = 1.0 / _pair_compliance(pinion, gear, path, travel_all[first], crack, fillet_foundation)
    cracked = np.bincount(row, weights=cracked_pairs, minlength=n_points)
    return angle, healthy, cracked


def mesh_stiffness_curve(
    pinion: SpurGearGeometry,
    gear: SpurGearGeometry,
    crack: ToothRootCrack | None = None,
    n_points: int = DEFAULT_POINTS,
    *,
    fillet_foundation: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Mesh stiffness of the pair over one revolution, single and double tooth-pair contact summed.

    Parameters
    ----------
    pinion, gear : SpurGearGeometry
        Driving and driven gear.
    crack : ToothRootCrack or None
        The crack of tooth 0 of the driving gear (or of the driven gear, ``crack.gear ==
        "driven"``), whose stiffness is used while that tooth is in mesh.
    n_points : int
        Samples per revolution (uniform, endpoint excluded).
    fillet_foundation : bool
        Include the gear-body stiffness k_f (default True).

    Returns
    -------
    mesh_angle : ndarray, shape (n_points,)
        Rotation angle (rad) of the cracked gear (the pinion when ``crack`` is None), 2 pi i /
        n_points. Tooth j of that gear comes into mesh at 2 pi j / Z and stays for epsilon 2
        pi / Z, so tooth 0 (the cracked one) is engaged on [0, epsilon 2 pi / Z) and the
        previous tooth on [0, (epsilon - 1) 2 pi / Z) (double contact).
    stiffness : ndarray, shape (n_points,)
        k(theta) = sum over the engaged pairs of :func:`pair_stiffness` (N/m).
    """
    angle, healthy, cracked = _curves(pinion, gear, crack, n_points, fillet_foundation)
    return angle, (healthy if crack is None else cracked)


def crack_stiffness_factor(
    pinion: SpurGearGeometry,
    gear: SpurGearGeometry,
    depth: float,
    angle: float = DEFAULT_CRACK_ANGLE,
    n_points: int = DEFAULT_POINTS,
    *,
    cracked: str = "driving",
    fillet_foundation: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """k_cracked(theta) / k_healthy(theta) over one revolution of the cracked gear.

    The factor the simulator multiplies its mesh stiffness by: exactly 1 while the cracked
    tooth (tooth 0, engaged from angle 0) is out of mesh, below 1 while it is in mesh.

    Parameters
    ----------
    pinion, gear : SpurGearGeometry
        Driving and driven gear.
    depth : float
        Crack depth q (m).
    angle : float
        Crack angle nu to the centre line (rad), default 45 degrees.
    n_points : int
        Samples per revolution (uniform from 0, endpoint excluded).
    cracked : str
        "driving" (default) or "driven".
    fillet_foundation : bool
        Include k_f in both curves (default True). With it the crack's share of the pair
        compliance, hence the drop, is smaller.

    Returns
    -------
    mesh_angle : ndarray, shape (n_points,)
        Rotation of the cracked gear (rad), 0 where the cracked tooth comes into mesh.
    factor : ndarray, shape (n_points,)
        In (0, 1]. It does not depend on the face width nor on E (every compliance is
        proportional to 1 / (E L)) when both gears share them.

    Examples
    --------
    >>> pinion = geometry_from_base_radius(0.05, 16)  # the simulator's 16/16 pair
    >>> round(contact_ratio(pinion, pinion), 3)
    1.499
    >>> theta, factor = crack_stiffness_factor(pinion, pinion, depth=2e-3)
    >>> engaged = theta < contact_ratio(pinion, pinion) * 2 * np.pi / 16
    >>> bool(np.all(factor[~engaged] == 1.0)), bool(np.all(factor[engaged] < 1.0))
    (True, True)
    """
    crack = ToothRootCrack(depth=depth, angle=angle, gear=cracked)
    mesh_angle, healthy, cracked_curve = _curves(pinion, gear, crack, n_points, fillet_foundation)
    return mesh_angle, cracked_curve / healthy


def equivalent_severity(
    pinion: SpurGearGeometry,
    gear: SpurGearGeometry,
    depth: float,
    angle: float = DEFAULT_CRACK_ANGLE,
    n_points: int = DEFAULT_POINTS,
    *,
    cracked: str = "driving",
    fillet_foundation: bool = True,
) -> float:
    """1 - min(factor) of :func:`crack_stiffness_factor`: the largest fractional stiffness drop."""
    _, factor = crack_stiffness_factor(
        pinion, gear, depth, angle, n_points, cracked=cracked, fillet_foundation=fillet_foundation
    )
    return float(1.0 - factor.min())


def depth_crack(
    physical: GearPairPhysical,
    depth: float,
    *,
    crack_angle: float = DEFAULT_CRACK_ANGLE,
    gear: str = "driving",
    tooth: int = 0,
    pressure_angle: float = math.radians(20.0),
) -> ToothCrack:
    """The simulator's crack for a root crack ``depth`` (m) deep on ``tooth`` of ``gear``.

    Both gears are standard spur gears of the pair's base radii and teeth
    (:func:`geometry_from_base_radius`); the stiffness profile is
    :func:`crack_stiffness_factor`, which starts where the cracked tooth comes into mesh. The
    simulator's tooth k is in the middle of its single-contact zone at angle k 2 pi / Z (the
    mesh stiffness k(t) is lowest there, and the manufacturing errors are placed so too), so
    the profile is turned back by half the contact ratio of a pitch
    (:func:`gearcm.simulate.kinematics.crack_factor_by_angle` reads it from the tooth's angle).

    Returns
    -------
    ToothCrack
        With ``profile``, ``depth_m`` and the severity 1 - min(profile).
    """
    pinion = geometry_from_base_radius(
        physical.base_radius_driving, physical.teeth_driving, pressure_angle=pressure_angle
    )
    wheel = geometry_from_base_radius(physical.base_radius_driven, physical.teeth_driven, pressure_angle=pressure_angle)
    _, factor = crack_stiffness_factor(pinion, wheel, depth, crack_angle, cracked=gear)
    teeth = physical.teeth_driving if gear == "driving" else physical.teeth_driven
    shift = round(factor.size * contact_ratio(pinion, wheel) / (2 * teeth))
    return ToothCrack.from_profile(np.roll(factor, -shift), gear=gear, tooth=tooth, depth_m=depth)
