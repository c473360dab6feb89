"""Compiled kernels of the four-inertia impact-meshing gear train (seed 001).

State (SI, along the line of action, relative to the mean rotation):

    y = (u, u', z, z', w, w'),   u = x3 - x1 (drive shaft twist), z = x1 - x2 (mesh),
                                 w = x2 - x4 (load shaft twist)

Contact modes (``mode``):

    0      free flight, |z| < b (or a residual overlap just after a damped separation)
    +1/-1  elastic meshing on the drive / back flank: P = k(t)(z -+ b) + c z'
    +2/-2  impacting chatter past its accumulation point: z = +-b held by the impulses,
           whose mean is the constraint force that keeps z'' = 0 (see ``_field``)

Each grid interval is integrated by fixed RK4 steps inside one smooth vector field; when a
step ends on the wrong side of a switching surface, the crossing is located by Illinois
regula falsi on the RK4 map of the partial step (as simulate.gear_pair does) and the
transition rule of that surface is applied there:

* gap closes (b - s z = 0, s = +-1, approaching): impact, z'+ = -e z'-, with the momenta of
  m1 and m2 conserved; or, if the remaining chatter would accumulate within ``tau`` (the
  closing acceleration a = s z''_free > 0, G1 > 0), the whole tail is replaced by its limit:
  a plastic impact, then the constrained motion for the analytic accumulation time
  2 e v / (a (1 - e)) (v: approach speed of this impact), then meshing;
* contact force returns to zero (k (s z - b) + c s z' = 0, decreasing): separation;
* in a residual overlap, the virtual contact force rises through zero: re-meshing;
* end of the chatter tail: meshing if the free closing acceleration is still positive
  (G1 > 0), else the teeth part without a further impact (grazing).

A step that starts and ends inside the gap but approaches the flank and recedes within the
step (a grazing hop) is caught by the cubic Hermite interpolant of the gap, so no impact is
missed between grid points.

Cost (docs/impact.md, Benchmark): an event-free interval is advanced by the inlined
``_clean_step`` (one RK4 step, 3 cosines when meshing, none in free flight without F3/F4),
with the parameters passed by value as a tuple, so no array reference counting per step;
intervals with a crossing go to ``_advance_events``. The sweep kernels deal their cases
round-robin to the threads.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import cast

import numpy as np
from numba import njit, prange
from numba.np.unsafe.ndarray import to_fixed_tuple as _to_fixed_tuple

# numba types the intrinsic by its compile-time signature (typingctx, array, length); in
# jitted code it is called as (array, length) and gives a tuple of the array's floats
to_fixed_tuple = cast(Callable[[np.ndarray, int], tuple[float, ...]], _to_fixed_tuple)

# Indices of the packed parameter vector (see ImpactTrain.packed()).
M1, M2, M3, M4 = 0, 1, 2, 3
K3, K4, C3, C4, CM = 4, 5, 6, 7, 8
K0, KW, WM, PHM = 9, 10, 11, 12
FIN, FOUT, FINA, FOUTA, WF, PHF = 13, 14, 15, 16, 17, 18
HALF_BACKLASH, RESTITUTION, CHATTER_TAU, GRAZE_SPEED = 19, 20, 21, 22
N_PARAMS = 23

# Event kinds of the event log.
EV_IMPACT = 1
EV_MESH = 2  # onset of elastic meshing
EV_SEPARATION = 3
EV_ACCUMULATION = 4  # chatter tail replaced by its limit; value = accumulation time (s)
EV_GRAZE = 5  # chatter tail ended with an opening force: the teeth part without impact

# Counters array layout.
CT_EVENTS, CT_IMPACTS, CT_LOGGED = 0, 1, 2

_MAX_EVENTS_PER_INTERVAL = 200


@njit(cache=True, inline="always")
def _excitation(t, kf, mode, p):
    """The time-varying coefficients at time t (s): (k, c_f).

    k = (k0 + kw cos(w_m t + phi_m)) kf (N/m) is evaluated only in the meshing modes +-1
    (free flight and the chatter tail do not use it: 0 there); c_f = cos(w_f t + phi_f) only
    when a load fluctuation F3 or F4 is set (0 otherwise, which leaves F_in, F_out exactly
    unchanged). So a free-flight RK4 step of the unfluctuated train needs no cosine and a
    meshing one three (t, t + h/2, t + h), against eight when each stage evaluated both.
    """
    k = 0.0
    if mode == 1 or mode == -1:
        k = _stiffness(t, kf, p)
    fluct = 0.0
    if p[FINA] != 0.0 or p[FOUTA] != 0.0:
        fluct = math.cos(p[WF] * t + p[PHF])
    return k, fluct


@njit(cache=True, inline="always")
def _field_k(u, vu, z, vz, w, vw, mode, k, fluct, fx, p):
    """Relative accelerations (u'', z'', w'') and the signed mesh force P in ``mode``, given
    the mesh stiffness k (N/m) and the fluctuation cosine c_f of :func:`_excitation`.

    m3 x3'' = F_in - S3, m1 x1'' = S3 - P, m2 x2'' = P - S4, m4 x4'' = S4 - F_out with the
    shaft forces S3 = k3 u + c3 u', S4 = k4 w + c4 w', F_in = F1/r_b1 + F3/r_b1 c_f + fx,
    F_out = F2/r_b2 + F4/r_b2 c_f; P = k (z -+ b) + c z' (mode +-1), 0 (mode 0), the
    constraint force (m2 S3 + m1 S4) / (m1 + m2) that holds z'' = 0 (mode +-2).
    """
    m1 = p[M1]
    m2 = p[M2]
    s3 = p[K3] * u + p[C3] * vu
    s4 = p[K4] * w + p[C4] * vw
    fin = p[FIN] + p[FINA] * fluct + fx
    fout = p[FOUT] + p[FOUTA] * fluct
    b = p[HALF_BACKLASH]
    if mode == 0:
        force = 0.0
    elif mode == 1 or mode == -1:
        force = k * (z - mode * b) + p[CM] * vz
    else:
        force = (m2 * s3 + m1 * s4) / (m1 + m2)
    a1 = (s3 - force) / m1
    a2 = (force - s4) / m2
    a3 = (fin - s3) / p[M3]
    a4 = (s4 - fout) / p[M4]
    return a3 - a1, a1 - a2, a2 - a4, force


@njit(cache=True, inline="always")
def _field(t, u, vu, z, vz, w, vw, mode, kf, fx, p):
    """:func:`_field_k` at time t (s) with the crack factor kf and the extra drive force fx (N)."""
    k, fluct = _excitation(t, kf, mode, p)
    return _field_k(u, vu, z, vz, w, vw, mode, k, fluct, fx, p)


@njit(cache=True, inline="always")
def _stiffness(t, kf, p):
    return (p[K0] + p[KW] * math.cos(p[WM] * t + p[PHM])) * kf


@njit(cache=True)
def _rk4(t, h, y, mode, kf0, dkf, fx0, dfx, tk, p):
    """One classical RK4 step of length h (s) from time t in a fixed mode; kf, fx are linear
    in time: kf(t') = kf0 + dkf (t' - tk).

    The excitation (k, c_f) is evaluated once at each of the three stage times t, t + h/2
    (shared by stages 2 and 3) and t + h. Returns the new state (6-tuple) and the mesh
    stiffness k(t + h) (N/m; 0 outside the meshing modes), which the caller reuses for the
    contact-force switching function at the end of the step.
    """
    u, vu, z, vz, w, vw = y
    th = t + 0.5 * h
    te = t + h
    kf_a = kf0 + dkf * (t - tk)
    kf_h = kf0 + dkf * (th - tk)
    kf_e = kf0 + dkf * (te - tk)
    fx_a = fx0 + dfx * (t - tk)
    fx_h = fx0 + dfx * (th - tk)
    fx_e = fx0 + dfx * (te - tk)
    k_a, c_a = _excitation(t, kf_a, mode, p)
    k_h, c_h = _excitation(th, kf_h, mode, p)
    k_e, c_e = _excitation(te, kf_e, mode, p)
    a1u, a1z, a1w, _ = _field_k(u, vu, z, vz, w, vw, mode, k_a, c_a, fx_a, p)
    u2 = u + 0.5 * h * vu
    vu2 = vu + 0.5 * h * a1u
    z2 = z + 0.5 * h * vz
    vz2 = vz + 0.5 * h * a1z
    w2 = w + 0.5 * h * vw
    vw2 = vw + 0.5 * h * a1w
    a2u, a2z, a2w, _ = _field_k(u2, vu2, z2, vz2, w2, vw2, mode, k_h, c_h, fx_h, p)
    u3 = u + 0.5 * h * vu2
    vu3 = vu + 0.5 * h * a2u
    z3 = z + 0.5 * h * vz2
    vz3 = vz + 0.5 * h * a2z
    w3 = w + 0.5 * h * vw2
    vw3 = vw + 0.5 * h * a2w
    a3u, a3z, a3w, _ = _field_k(u3, vu3, z3, vz3, w3, vw3, mode, k_h, c_h, fx_h, p)
    u4 = u + h * vu3
    vu4 = vu + h * a3u
    z4 = z + h * vz3
    vz4 = vz + h * a3z
    w4 = w + h * vw3
    vw4 = vw + h * a3w
    a4u, a4z, a4w, _ = _field_k(u4, vu4, z4, vz4, w4, vw4, mode, k_e, c_e, fx_e, p)
    h6 = h / 6.0
    return (
        u + h6 * (vu + 2.0 * vu2 + 2.0 * vu3 + vu4),
        vu + h6 * (a1u + 2.0 * a2u + 2.0 * a3u + a4u),
        z + h6 * (vz + 2.0 * vz2 + 2.0 * vz3 + vz4),
        vz + h6 * (a1z + 2.0 * a2z + 2.0 * a3z + a4z),
        w + h6 * (vw + 2.0 * vw2 + 2.0 * vw3 + vw4),
        vw + h6 * (a1w + 2.0 * a2w + 2.0 * a3w + a4w),
    ), k_e


@njit(cache=True, inline="always")
def _switching_k(y, kind, side, k, p):
    """The switching function watched in a mode: >= 0 while the mode holds.

    kind 0: gap b - s z (free flight towards flank s); kind 1: contact force
    k (s z - b) + c s z' (meshing on flank s); kind 2: minus the virtual contact force
    (a residual overlap on flank s that may re-mesh). k: the mesh stiffness (N/m) at the
    time of y (unused for kind 0).
    """
    z = y[2]
    vz = y[3]
    b = p[HALF_BACKLASH]
    if kind == 0:
        return b - side * z
    force = k * (side * z - b) + p[CM] * side * vz
    return force if kind == 1 else -force


@njit(cache=True, inline="always")
def _switching(t, y, kind, side, kf, p):
    """:func:`_switching_k` at time t (s), the stiffness evaluated there if kind needs it."""
    k = 0.0
    if kind != 0:
        k = _stiffness(t, kf, p)
    return _switching_k(y, kind, side, k, p)


@njit(cache=True, inline="always")
def _switching_after(t, y, mode, kind, side, kf, k_step, p):
    """:func:`_switching` at the end time t of an RK4 step that returned k_step = k(t):
    in the meshing modes the step's own stiffness is reused (same time, same value)."""
    if kind != 0 and (mode == 1 or mode == -1):
        return _switching_k(y, kind, side, k_step, p)
    return _switching(t, y, kind, side, kf, p)


@njit(cache=True)
def _log(ev_t, ev_kind, ev_v, counters, t, kind, value):
    counters[CT_EVENTS] += 1
    if kind == EV_IMPACT:
        counters[CT_IMPACTS] += 1
    n = counters[CT_LOGGED]
    if n < ev_t.shape[0]:
        ev_t[n] = t
        ev_kind[n] = kind
        ev_v[n] = value
        counters[CT_LOGGED] = n + 1


@njit(cache=True)
def _hermite_dips(f0, d0, f1, d1, h):
    """Time in (0, h) of a negative minimum of the cubic Hermite interpolant, or -1."""
    best = -1.0
    lowest = 0.0
    for i in range(1, 16):
        s = i / 16.0
        h00 = 2 * s**3 - 3 * s**2 + 1
        h10 = s**3 - 2 * s**2 + s
        h01 = -2 * s**3 + 3 * s**2
        h11 = s**3 - s**2
        value = h00 * f0 + h10 * h * d0 + h01 * f1 + h11 * h * d1
        if value < lowest:
            lowest = value
            best = s * h
    return best


@njit(cache=True)
def _locate(t, y, mode, kind, side, lo, f_lo, hi, f_hi, kf0, dkf, fx0, dfx, tk, p):
    """Root in (lo, hi] of the switching function along the RK4 map (Illinois regula falsi)."""
    which = 0
    for _ in range(80):
        theta = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        if not (lo < theta <= hi):
            theta = 0.5 * (lo + hi)
        ye, k_e = _rk4(t, theta, y, mode, kf0, dkf, fx0, dfx, tk, p)
        kf = kf0 + dkf * (t + theta - tk)
        g = _switching_after(t + theta, ye, mode, kind, side, kf, k_e, p)
        if g <= 0.0:  # on the surface counts as past it, so `hi` always tracks the root
            hi, f_hi = theta, g
            if which == 1:
                f_lo *= 0.5
            which = 1
        else:
            lo, f_lo = theta, g
            if which == -1:
                f_hi *= 0.5
            which = -1
        if hi - lo <= 1e-14 * (1.0 + abs(t)) or g == 0.0:
            break
    # Land just past the surface (f < 0) so the new mode starts on its own side.
    if theta != hi:
        theta = hi
        ye, _ = _rk4(t, theta, y, mode, kf0, dkf, fx0, dfx, tk, p)
    return theta, ye


@njit(cache=True)
def _inside_point(t, y, mode, kind, side, hi, kf0, dkf, fx0, dfx, tk, p):
    """A time in (0, hi) where the switching function is > 0, for a step that starts on the
    surface (right after an impact or a mode change); -1 if none is found."""
    theta = hi
    for _ in range(60):
        theta *= 0.5
        ye, k_e = _rk4(t, theta, y, mode, kf0, dkf, fx0, dfx, tk, p)
        kf = kf0 + dkf * (t + theta - tk)
        g = _switching_after(t + theta, ye, mode, kind, side, kf, k_e, p)
        if g > 0.0:
            return theta, g
    return -1.0, 0.0


@njit(cache=True)
def _free_flight_event(t_now, hh, y, yn, kf0, dkf, fx0, dfx, tk, p):
    """The first switching surface crossed by a free-flight step y -> yn over [t_now, t_now + hh].

    Per flank s = +-1: the gap b - s z turning negative (kind 0), or, in a residual overlap
    s z > b after a damped separation, the virtual contact force rising through zero
    (kind 2); a gap that stays positive at both ends but whose cubic Hermite interpolant
    dips below zero (approach then recession inside the step) is confirmed by an RK4 step
    to the dip (a grazing hop). Returns (kind, side, hi, f_hi, f_lo): kind -1 if the step is
    clean, else the end time hi (s after t_now) bracketing the crossing and the switching
    function there and at the start.
    """
    b = p[HALF_BACKLASH]
    event_kind = -1
    event_side = 0
    f_lo = 0.0
    f_hi = 0.0
    hi = hh
    kf_end = kf0 + dkf * (t_now + hh - tk)
    for side in (1, -1):
        overlap = side * y[2] > b
        kind = 2 if overlap else 0
        kf_start = kf0 + dkf * (t_now - tk)
        f0 = _switching(t_now, y, kind, side, kf_start, p)
        f1 = _switching(t_now + hh, yn, kind, side, kf_end, p)
        if overlap and side * yn[2] <= b:
            continue  # the overlap closed: plain free flight
        cand_hi = hh
        if f1 >= 0.0:
            if kind != 0:
                continue
            # Approach then recession inside the step: a grazing hop may hide here.
            d0 = -side * y[3]
            d1 = -side * yn[3]
            if not (d0 < 0.0 and d1 > 0.0):
                continue
            dip = _hermite_dips(f0, d0, f1, d1, hh)
            if dip < 0.0:
                continue
            yd, _ = _rk4(t_now, dip, y, 0, kf0, dkf, fx0, dfx, tk, p)
            f1 = _switching(t_now + dip, yd, kind, side, kf0 + dkf * (t_now + dip - tk), p)
            if f1 >= 0.0:
                continue
            cand_hi = dip
        if cand_hi < hi or event_kind < 0:
            event_kind = kind
            event_side = side
            hi = cand_hi
            f_hi = f1
            f_lo = f0
    return event_kind, event_side, hi, f_hi, f_lo


@njit(cache=True, inline="always")
def _clean_step(t, h, y, mode, kf0, dkf, fx0, dfx, p):
    """The RK4 step over [t, t + h] if it crosses no switching surface: (True, y(t + h));
    else (False, y) and the interval must go to :func:`_advance_events`. Chatter tails
    (mode +-2) always go there. The same step and checks as :func:`_advance_events` makes,
    so the result is the same to the last bit either way."""
    if mode != 2 and mode != -2:
        yn, k_end = _rk4(t, h, y, mode, kf0, dkf, fx0, dfx, t, p)
        if mode == 0:
            kind, _, _, _, _ = _free_flight_event(t, h, y, yn, kf0, dkf, fx0, dfx, t, p)
            if kind < 0:
                return True, yn
        elif not (_switching_k(yn, 1, mode, k_end, p) < 0.0):
            return True, yn
    return False, y


@njit(cache=True)
def _advance_events(t, h, y, mode, stuck_end, kf0, dkf, fx0, dfx, p, ev_t, ev_kind, ev_v, counters):
    """Advance the state over one grid interval [t, t + h], handling every event inside.

    Returns (y, mode, stuck_end) at t + h. ``kf`` (crack factor of the mesh stiffness) and
    ``fx`` (extra drive force, N) are linear over the interval: kf0 + dkf (t' - t).
    """
    tk = t
    b = p[HALF_BACKLASH]
    m1 = p[M1]
    m2 = p[M2]
    e = p[RESTITUTION]
    done = 0.0
    n_events = 0
    while done < h:
        t_now = t + done
        hh = h - done
        if mode == 2 or mode == -2:
            if stuck_end - t_now < hh:
                hh = max(stuck_end - t_now, 0.0)
        yn, k_end = _rk4(t_now, hh, y, mode, kf0, dkf, fx0, dfx, tk, p)
        event_kind = -1
        event_side = 0
        lo = 0.0
        f_lo = 0.0
        f_hi = 0.0
        hi = hh
        if mode == 0 and n_events < _MAX_EVENTS_PER_INTERVAL:
            event_kind, event_side, hi, f_hi, f_lo = _free_flight_event(t_now, hh, y, yn, kf0, dkf, fx0, dfx, tk, p)
        elif (mode == 1 or mode == -1) and n_events < _MAX_EVENTS_PER_INTERVAL:
            f1 = _switching_k(yn, 1, mode, k_end, p)  # k_end = k(t_now + hh) from the step
            if f1 < 0.0:
                event_kind = 1
                event_side = mode
                f_hi = f1
                f_lo = _switching(t_now, y, 1, mode, kf0 + dkf * (t_now - tk), p)
        if event_kind < 0:
            y = yn
            done += hh
            if (mode == 2 or mode == -2) and t + done >= stuck_end - 1e-15 * (1.0 + abs(stuck_end)):
                side = mode // 2
                _, az, _, _ = _field(
                    t + done,
                    y[0],
                    y[1],
                    y[2],
                    y[3],
                    y[4],
                    y[5],
                    0,
                    kf0 + dkf * (t + done - tk),
                    fx0 + dfx * (t + done - tk),
                    p,
                )
                if side * az > 0.0:
                    mode = side
                    _log(ev_t, ev_kind, ev_v, counters, t + done, EV_MESH, 0.0)
                else:
                    mode = 0
                    _log(ev_t, ev_kind, ev_v, counters, t + done, EV_GRAZE, 0.0)
            continue
        # Locate the switching time inside (0, hi].
        if f_lo <= 0.0:
            lo, f_lo = _inside_point(t_now, y, mode, event_kind, event_side, hi, kf0, dkf, fx0, dfx, tk, p)
            if lo < 0.0:
                lo = 0.0
                f_lo = 0.0
        if f_lo > 0.0:
            theta, ye = _locate(t_now, y, mode, event_kind, event_side, lo, f_lo, hi, f_hi, kf0, dkf, fx0, dfx, tk, p)
        else:
            theta = hi * 1e-12
            ye, _ = _rk4(t_now, theta, y, mode, kf0, dkf, fx0, dfx, tk, p)
        t_ev = t_now + theta
        done += theta
        n_events += 1
        u, vu, z, vz, w, vw = ye
        side = event_side
        if event_kind == 1:  # contact force back to zero: separation
            mode = 0
            y = ye
            _log(ev_t, ev_kind, ev_v, counters, t_ev, EV_SEPARATION, vz)
        elif event_kind == 2:  # virtual contact force rises in an overlap: meshing again
            mode = side
            y = ye
            _log(ev_t, ev_kind, ev_v, counters, t_ev, EV_MESH, vz)
        else:  # the gap closes: impact on flank `side`
            z = side * b
            approach = side * vz
            _, az, _, _ = _field(t_ev, u, vu, z, vz, w, vw, 0, kf0 + dkf * (t_ev - tk), fx0 + dfx * (t_ev - tk), p)
            closing = side * az
            share2 = m2 / (m1 + m2)
            share1 = m1 / (m1 + m2)
            if approach <= p[GRAZE_SPEED]:
                # Arrival with (numerically) zero speed: no impulse to apply.
                if closing > 0.0:
                    vu += share2 * vz
                    vw += share1 * vz
                    vz = 0.0
                    mode = side
                    _log(ev_t, ev_kind, ev_v, counters, t_ev, EV_MESH, 0.0)
                else:
                    vz = -vz
                y = (u, vu, z, vz, w, vw)
                continue
            _log(ev_t, ev_kind, ev_v, counters, t_ev, EV_IMPACT, approach)
            accumulation = -1.0
            if closing > 0.0 and e < 1.0:
                accumulation = 2.0 * e * approach / (closing * (1.0 - e))
            if accumulation >= 0.0 and accumulation <= p[CHATTER_TAU]:
                # The tail of the chatter sequence, replaced by its limit: a plastic impact
                # (momentum conserving) then the constrained motion until accumulation.
                vu += share2 * vz
                vw += share1 * vz
                vz = 0.0
                _log(ev_t, ev_kind, ev_v, counters, t_ev, EV_ACCUMULATION, accumulation)
                if accumulation > 0.0:
                    mode = 2 * side
                    stuck_end = t_ev + accumulation
                else:
                    mode = side
                    _log(ev_t, ev_kind, ev_v, counters, t_ev, EV_MESH, 0.0)
            else:
                # Newton's restitution law with the momenta of m1, m2 conserved.
                vu += (1.0 + e) * share2 * vz
                vw += (1.0 + e) * share1 * vz
                vz = -e * vz
            y = (u, vu, z, vz, w, vw)
    return y, mode, stuck_end


@njit(cache=True)
def _forcing_at(values, k, default):
    if values.shape[0] == 1:
        return default, 0.0
    return values[k], values[k + 1] - values[k]


@njit(cache=True)
def integrate_impact_train(
    packed,
    t0,
    step,
    n_intervals,
    substeps,
    y0,
    mode0,
    stuck_end0,
    stiffness_factor,
    drive_force,
    store_start,
    store_stride,
    event_capacity,
):
    """Integrate from (y0, mode0) at t0 over n_intervals grid intervals of ``step`` seconds.

    ``stuck_end0`` is the end time (s) of a chatter tail in progress (mode +-2), as returned
    by a previous call; any value <= t0 when the run does not continue a tail.

    ``stiffness_factor`` and ``drive_force`` (N, added to F_in) are sampled at the grid times
    t0 + k step, k = 0..n_intervals (shape (n_intervals + 1,)), and interpolated linearly; a
    shape (1,) array means "none" (factor 1, no extra force). States are stored at grid
    points k = store_start, store_start + store_stride, ... (k >= 1).

    Returns states (n_store, 6), modes (n_store,), relative acceleration z'' (n_store,),
    mesh force P (n_store,), the event log (times, kinds, values; the first
    ``counters[2]`` entries are valid), counters (events, impacts, logged), the final
    state (6,), mode and chatter end time.
    """
    p = to_fixed_tuple(packed, N_PARAMS)  # by value in the hot calls: no reference counting
    if store_start < 1:
        store_start = 1
    n_store = 0
    if n_intervals >= store_start:
        n_store = (n_intervals - store_start) // store_stride + 1
    states = np.empty((n_store, 6))
    modes = np.empty(n_store, dtype=np.int64)
    accel = np.empty(n_store)
    force = np.empty(n_store)
    ev_t = np.empty(event_capacity)
    ev_kind = np.empty(event_capacity, dtype=np.int64)
    ev_v = np.empty(event_capacity)
    counters = np.zeros(3, dtype=np.int64)
    y = (y0[0], y0[1], y0[2], y0[3], y0[4], y0[5])
    mode = mode0
    stuck_end = stuck_end0 if mode0 == 2 or mode0 == -2 else t0
    h = step / substeps
    j = 0
    for k in range(n_intervals):
        t = t0 + k * step
        kf0, dkf = _forcing_at(stiffness_factor, k, 1.0)
        fx0, dfx = _forcing_at(drive_force, k, 0.0)
        dkf /= step
        dfx /= step
        for i in range(substeps):
            ts = t + i * h
            kfs = kf0 + dkf * (ts - t)
            fxs = fx0 + dfx * (ts - t)
            clean, yn = _clean_step(ts, h, y, mode, kfs, dkf, fxs, dfx, p)
            if clean:
                y = yn
            else:
                y, mode, stuck_end = _advance_events(
                    ts, h, y, mode, stuck_end, kfs, dkf, fxs, dfx, p, ev_t, ev_kind, ev_v, counters
                )
        kk = k + 1
        if kk >= store_start and (kk - store_start) % store_stride == 0 and j < n_store:
            te = t0 + kk * step
            kf = kf0 + dkf * step
            fx = fx0 + dfx * step
            au, az, aw, pf = _field(te, y[0], y[1], y[2], y[3], y[4], y[5], mode, kf, fx, p)
            for c in range(6):
                states[j, c] = y[c]
            modes[j] = mode
            accel[j] = az
            force[j] = pf
            j += 1
    final = np.array([y[0], y[1], y[2], y[3], y[4], y[5]])
    return states, modes, accel, force, ev_t, ev_kind, ev_v, counters, final, mode, stuck_end


@njit(cache=True)
def _run_free(p, t, step, n, y, mode, stuck_end, ev_t, ev_kind, ev_v, counters):
    for k in range(n):
        tk = t + k * step
        clean, yn = _clean_step(tk, step, y, mode, 1.0, 0.0, 0.0, 0.0, p)
        if clean:
            y = yn
        else:
            y, mode, stuck_end = _advance_events(
                tk, step, y, mode, stuck_end, 1.0, 0.0, 0.0, 0.0, p, ev_t, ev_kind, ev_v, counters
            )
    return y, mode, stuck_end


@njit(cache=True)
def largest_lyapunov_kernel(packed, step, samples_per_period, transient_periods, periods, y0, scales, d0):
    """Largest Lyapunov exponent (1/s) by two nearby trajectories renormalised (Benettin).

    The perturbed trajectory obeys the same event rules, so the jumps of the impact map are
    part of both flows (the saltation is sampled, not linearised). Distances are measured
    once per mesh period in the scaled state (y / scales), and renormalised to d0 only when
    both trajectories are in the same smooth mode (0 or +-1) and went through the same
    number of events in the period: when one has impacted and the other not yet, their
    distance is the impact's velocity jump times the switching-time offset, not the growth
    of the perturbation, so the measurement waits for the next period. The first periods // 10 renormalisations (alignment with the
    most expanding direction) are not counted. Returns (exponent, renormalisations counted).
    """
    p = to_fixed_tuple(packed, N_PARAMS)
    ev_t = np.empty(0)
    ev_kind = np.empty(0, dtype=np.int64)
    ev_v = np.empty(0)
    counters = np.zeros(3, dtype=np.int64)
    counters_p = np.zeros(3, dtype=np.int64)
    y = (y0[0], y0[1], y0[2], y0[3], y0[4], y0[5])
    y, mode, stuck = _run_free(
        p, 0.0, step, transient_periods * samples_per_period, y, 0, 0.0, ev_t, ev_kind, ev_v, counters
    )
    t = transient_periods * samples_per_period * step
    # Initial perturbation: equal parts along every scaled coordinate.
    unit = d0 / math.sqrt(6.0)
    yp = (
        y[0] + unit * scales[0],
        y[1] + unit * scales[1],
        y[2] + unit * scales[2],
        y[3] + unit * scales[3],
        y[4] + unit * scales[4],
        y[5] + unit * scales[5],
    )
    mode_p = mode
    stuck_p = stuck
    total = 0.0
    renorms = 0
    t_start = t
    t_last = t
    # The first renormalisations only align the perturbation with the most expanding
    # direction; their growth is not the exponent.
    discard = periods // 10
    for period in range(periods + discard):
        y, mode, stuck = _run_free(p, t, step, samples_per_period, y, mode, stuck, ev_t, ev_kind, ev_v, counters)
        yp, mode_p, stuck_p = _run_free(
            p, t, step, samples_per_period, yp, mode_p, stuck_p, ev_t, ev_kind, ev_v, counters_p
        )
        t += samples_per_period * step
        same_events = counters[CT_EVENTS] == counters_p[CT_EVENTS]
        counters_p[CT_EVENTS] = counters[CT_EVENTS]
        if mode != mode_p or mode == 2 or mode == -2 or not same_events:
            continue
        d = 0.0
        for c in range(6):
            d += ((yp[c] - y[c]) / scales[c]) ** 2
        d = math.sqrt(d)
        if d == 0.0 or not math.isfinite(d):
            continue
        if period < discard:
            t_start = t
            t_last = t
        else:
            total += math.log(d / d0)
            renorms += 1
            t_last = t
        r = d0 / d
        yp = (
            y[0] + (yp[0] - y[0]) * r,
            y[1] + (yp[1] - y[1]) * r,
            y[2] + (yp[2] - y[2]) * r,
            y[3] + (yp[3] - y[3]) * r,
            y[4] + (yp[4] - y[4]) * r,
            y[5] + (yp[5] - y[5]) * r,
        )
    if renorms == 0 or t_last <= t_start:
        return np.nan, 0
    return total / (t_last - t_start), renorms


@njit(cache=True, parallel=True)
def poincare_sweep_kernel(params, steps, samples_per_period, transient_periods, kept_periods, y0, threads):
    """Stroboscopic (once per mesh period) samples of (z, z') for many parameter vectors.

    params: (n_cases, N_PARAMS); steps, samples_per_period: (n_cases,). Every case starts
    from y0 in free flight at t = 0. Returns points (n_cases, kept_periods, 2), the mode at
    each sample (n_cases, kept_periods) and the impact counts (n_cases,) over the whole run.
    ``threads``: numba.get_num_threads() of the caller (the cases are dealt round-robin to
    that many workers; passed in because a compiled call to it cannot be cached).
    """
    n_cases = params.shape[0]
    points = np.empty((n_cases, kept_periods, 2))
    modes = np.empty((n_cases, kept_periods), dtype=np.int64)
    impacts = np.zeros(n_cases, dtype=np.int64)
    # Cases round-robin over the threads: the cost per case falls with speed (steps per mesh
    # period ~ 1/n), so prange's equal contiguous chunks would leave one thread with the slow
    # low speeds (72 % of the work on 2 threads for 5,000-40,000 r/min).
    workers = max(1, min(threads, n_cases))
    for c in prange(workers):
        for i in range(c, n_cases, workers):
            _poincare_case(
                params[i],
                steps[i],
                samples_per_period[i],
                transient_periods,
                kept_periods,
                y0,
                points[i],
                modes[i],
                impacts,
                i,
            )
    return points, modes, impacts


@njit(cache=True)
def _poincare_case(packed, step, n, transient_periods, kept_periods, y0, points, modes, impacts, i):
    """One case of poincare_sweep_kernel; writes points (kept, 2), modes (kept,), impacts[i]."""
    p = to_fixed_tuple(packed, N_PARAMS)
    ev_t = np.empty(0)
    ev_kind = np.empty(0, dtype=np.int64)
    ev_v = np.empty(0)
    counters = np.zeros(3, dtype=np.int64)
    y = (y0[0], y0[1], y0[2], y0[3], y0[4], y0[5])
    y, mode, stuck = _run_free(p, 0.0, step, transient_periods * n, y, 0, 0.0, ev_t, ev_kind, ev_v, counters)
    t = transient_periods * n * step
    for j in range(kept_periods):
        y, mode, stuck = _run_free(p, t, step, n, y, mode, stuck, ev_t, ev_kind, ev_v, counters)
        t += n * step
        points[j, 0] = y[2]
        points[j, 1] = y[3]
        modes[j] = mode
    impacts[i] = counters[CT_IMPACTS]


@njit(cache=True, parallel=True)
def lyapunov_sweep_kernel(params, steps, samples_per_period, transient_periods, periods, y0, scales, d0, threads):
    """largest_lyapunov_kernel for many parameter vectors in parallel; scales (n_cases, 6);
    threads as poincare_sweep_kernel. Returns exponents (1/s) and renormalisation counts,
    each (n_cases,)."""
    n_cases = params.shape[0]
    exponents = np.empty(n_cases)
    renorms = np.empty(n_cases, dtype=np.int64)
    workers = max(1, min(threads, n_cases))
    for c in prange(workers):  # round-robin over the threads, as poincare_sweep_kernel
        for i in range(c, n_cases, workers):
            exponents[i], renorms[i] = largest_lyapunov_kernel(
                params[i], steps[i], samples_per_period[i], transient_periods, periods, y0, scales[i], d0
            )
    return exponents, renorms
