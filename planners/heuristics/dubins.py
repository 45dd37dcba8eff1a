"""Dubins car shortest path lengths and the Dubins airplane heuristic (paper Algorithm 1).

The Dubins car length is the shortest planar path between two poses (x, y, phi) for a car that
only moves forward with a minimum turning radius: the best of the six words LSL, RSR, LSR, RSL,
RLR and LRL (Dubins 1957; formulas as in Shkel & Lumelsky 2001 and A. Walker's `dubins.c`).
It agrees with OMPL's `DubinsStateSpace(r).distance` to 1e-9 relative
(tests/planners/test_dubins.py).

The Dubins airplane heuristic (paper Algorithm 1) turns that planar length into a 3-D one:

    t_min = d_xy / v,  t_z = |dz| / climb_max
    while t_z > t_min: t_min += 2 pi / turn_max     (a whole helical loop)
    d = sqrt((v t_min)^2 + dz^2)

Where Algorithm 1 is not admissible (the paper says it "may be inadmissible"): the helical loops
come in whole periods (2 pi / 0.025 = 251 s, 25 km of horizontal flight), but a real path can
absorb a climb that barely does not fit with a slightly longer planar path instead of a whole
loop, for example a gentle turn. The tests found exactly that: from any state to the end of one
gentle-turn (0.0025 rad/s) climbing or descending primitive, the Dubins car path at the 4 km
minimum radius is 0.63 m shorter than the 3 km arc flown, so t_z = 30 s exceeds t_min by a
hair and Algorithm 1 adds a 25 km loop to a 3 km edge. Every other single primitive (the
straight and hard-turn climbs included) stays a lower bound; over primitive sequences it
overestimates only when the climb time exceeds the planar Dubins time. The planner should use
the lower bound below (planners.heuristics.kernels does). `dubins_airplane_lower_bound`
replaces the loop by the admissible bound

    d = sqrt(max(d_xy, v t_z)^2 + dz^2)

(the planar path must be at least d_xy long and last at least t_z, and by Minkowski's
inequality a path of horizontal length L climbing dz is at least sqrt(L^2 + dz^2) long),
which the tests find never above the length actually flown over random primitive sequences.
Both are never below the straight-line 3-D distance.

Metres, seconds and radians throughout; the numba kernels take scalars so the planner's search
loop can call them without allocating.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from atc_env.dynamics import DubinsAirplane

TWO_PI = 2.0 * math.pi
# OMPL snaps an angle within this of 2 pi to 0: a segment of 2 pi - 1e-7 rad is a rounding
# artefact of an aligned pose, not a full loop.
_SNAP = 0.5e-6
# Centre distance (in radii) below which two same-sense circles count as one.
_COINCIDENT = 1e-9
# OMPL's DUBINS_ZERO: an inner tangent whose p^2 rounds a little below zero still exists.
_TANGENT_SLACK = -1e-7
# Relative slack when comparing the climb time with the planar time: t_z and t_min are equal
# for a straight climbing primitive, and rounding must not add a 25 km helix.
_TIME_SLACK = 1e-9


@numba.njit(cache=True, inline="always")
def _mod2pi(x: float) -> float:
    m = x - TWO_PI * math.floor(x / TWO_PI)
    if TWO_PI - m < _SNAP:
        return 0.0
    return m


@numba.njit(cache=True, nogil=True)
def dubins_car_length_nb(
    x0: float, y0: float, phi0: float, x1: float, y1: float, phi1: float, radius: float
) -> float:
    """Shortest Dubins car path length in metres between two poses, turning radius `radius` m."""
    dx = x1 - x0
    dy = y1 - y0
    d = math.hypot(dx, dy) / radius  # distance in turning radii (hypot: no underflow)
    # theta itself is not wrapped: snapping it near 2 pi would turn the whole geometry
    theta = math.atan2(dy, dx) if d > 0.0 else 0.0
    alpha = _mod2pi(phi0 - theta)
    beta = _mod2pi(phi1 - theta)
    sa = math.sin(alpha)
    sb = math.sin(beta)
    ca = math.cos(alpha)
    cb = math.cos(beta)
    c_ab = math.cos(alpha - beta)
    d_sq = d * d
    best = math.inf

    # LSL and RSR: the straight leg joins two circles of the same sense, so its length is the
    # distance between their centres (no square root of a difference, exact on pure arcs)
    for sense in (1.0, -1.0):  # +1 LSL, -1 RSR (mirror image)
        ux = d + sense * (sa - sb)
        uy = sense * (cb - ca)
        p = math.sqrt(ux * ux + uy * uy)
        if p < _COINCIDENT:
            # coincident circles: one arc; the direction between them is rounding noise
            length = _mod2pi(sense * (beta - alpha)) + p
        else:
            tmp = math.atan2(uy, ux)
            length = _mod2pi(sense * (tmp - alpha)) + p + _mod2pi(sense * (beta - tmp))
        best = min(best, length)
    # LSR and RSL: inner tangent, p^2 = |c2 - c1|^2 - 4; OMPL accepts p^2 down to -1e-7
    ux = d + sa + sb
    uy = ca + cb
    p_sq = ux * ux + uy * uy - 4.0
    if p_sq >= _TANGENT_SLACK:  # LSR
        p = math.sqrt(max(p_sq, 0.0))
        tmp = math.atan2(-uy, ux) - math.atan2(-2.0, p)
        length = _mod2pi(tmp - alpha) + p + _mod2pi(tmp - beta)
        best = min(best, length)
    ux = d - sa - sb
    p_sq = ux * ux + uy * uy - 4.0
    if p_sq >= _TANGENT_SLACK:  # RSL
        p = math.sqrt(max(p_sq, 0.0))
        tmp = math.atan2(uy, ux) - math.atan2(2.0, p)
        length = _mod2pi(alpha - tmp) + p + _mod2pi(beta - tmp)
        best = min(best, length)
    # RLR; the middle arc lies in [pi, 2 pi]: not snapped, or a 4 mm leg would come out as 0
    c = (6.0 - d_sq + 2.0 * c_ab + 2.0 * d * (sa - sb)) / 8.0
    if abs(c) <= 1.0:
        p = TWO_PI - math.acos(c)
        t = _mod2pi(alpha - math.atan2(ca - cb, d - sa + sb) + 0.5 * p)
        q = _mod2pi(alpha - beta - t + p)
        best = min(best, t + p + q)
    # LRL
    c = (6.0 - d_sq + 2.0 * c_ab + 2.0 * d * (sb - sa)) / 8.0
    if abs(c) <= 1.0:
        p = TWO_PI - math.acos(c)
        t = _mod2pi(-alpha - math.atan2(ca - cb, d + sa - sb) + 0.5 * p)
        q = _mod2pi(beta - alpha - t + p)
        best = min(best, t + p + q)
    # a path is never shorter than the chord; rounding in the branches above can undercut it
    return max(best, d) * radius


@numba.njit(cache=True, inline="always")
def _planar_and_climb(x0, y0, z0, phi0, x1, y1, z1, phi1, speed, max_turn_rate, max_climb_rate):
    """The shared start of both airplane kernels: the Dubins car length at the minimum turn
    radius (m), |dz| (m) and the climb time t_z (s; 0 when level, inf when the model cannot
    climb)."""
    d_xy = dubins_car_length_nb(x0, y0, phi0, x1, y1, phi1, speed / max_turn_rate)
    dz = abs(z1 - z0)
    if dz <= 0.0:
        t_z = 0.0
    elif max_climb_rate <= 0.0:
        t_z = math.inf
    else:
        t_z = dz / max_climb_rate
    return d_xy, dz, t_z


@numba.njit(cache=True, nogil=True)
def dubins_airplane_heuristic_nb(
    x0: float,
    y0: float,
    z0: float,
    phi0: float,
    x1: float,
    y1: float,
    z1: float,
    phi1: float,
    speed: float,
    max_turn_rate: float,
    max_climb_rate: float,
) -> float:
    """Paper Algorithm 1, metres (see the module docstring for where it is not admissible)."""
    d_xy, dz, t_z = _planar_and_climb(
        x0, y0, z0, phi0, x1, y1, z1, phi1, speed, max_turn_rate, max_climb_rate
    )
    if t_z == math.inf:
        return math.inf
    t_min = d_xy / speed
    if t_z > t_min * (1.0 + _TIME_SLACK):
        period = TWO_PI / max_turn_rate
        # the while loop of Algorithm 1, counted in closed form
        t_min += period * math.ceil((t_z - t_min) / period - _TIME_SLACK)
    return math.hypot(speed * t_min, dz)


@numba.njit(cache=True, nogil=True)
def dubins_airplane_lower_bound_nb(
    x0: float,
    y0: float,
    z0: float,
    phi0: float,
    x1: float,
    y1: float,
    z1: float,
    phi1: float,
    speed: float,
    max_turn_rate: float,
    max_climb_rate: float,
) -> float:
    """Admissible variant of Algorithm 1: sqrt(max(d_xy, v t_z)^2 + dz^2), metres."""
    d_xy, dz, t_z = _planar_and_climb(
        x0, y0, z0, phi0, x1, y1, z1, phi1, speed, max_turn_rate, max_climb_rate
    )
    if t_z == math.inf:
        return math.inf
    # speed * dz / climb (not speed * t_z): the same rounding as before, so plans stay bit-identical
    h = d_xy if dz <= 0.0 else max(d_xy, speed * dz / max_climb_rate)
    return math.hypot(h, dz)


@numba.njit(cache=True, nogil=True)
def _car_lengths(starts: np.ndarray, goals: np.ndarray, radius: float) -> np.ndarray:
    out = np.empty(starts.shape[0])
    for i in range(starts.shape[0]):
        out[i] = dubins_car_length_nb(
            starts[i, 0], starts[i, 1], starts[i, 2], goals[i, 0], goals[i, 1], goals[i, 2], radius
        )
    return out


@numba.njit(cache=True, nogil=True)
def _airplane(
    starts: np.ndarray, goals: np.ndarray, speed: float, turn: float, climb: float, admissible: bool
) -> np.ndarray:
    out = np.empty(starts.shape[0])
    for i in range(starts.shape[0]):
        s = starts[i]
        g = goals[i]
        if admissible:
            out[i] = dubins_airplane_lower_bound_nb(
                s[0], s[1], s[2], s[3], g[0], g[1], g[2], g[3], speed, turn, climb
            )
        else:
            out[i] = dubins_airplane_heuristic_nb(
                s[0], s[1], s[2], s[3], g[0], g[1], g[2], g[3], speed, turn, climb
            )
    return out


def _pairs(starts: np.ndarray, goals: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Broadcast starts and goals to (N, width) float64 arrays, checking shape and finiteness."""
    s = np.asarray(starts, dtype=np.float64)
    g = np.asarray(goals, dtype=np.float64)
    if s.shape[-1:] != (width,) or g.shape[-1:] != (width,):
        raise ValueError(
            f"states must have {width} components per row, got shapes {s.shape} and {g.shape}"
        )
    try:
        s, g = np.broadcast_arrays(np.atleast_2d(s), np.atleast_2d(g))
    except ValueError:
        raise ValueError(f"starts {s.shape} and goals {g.shape} do not broadcast") from None
    if s.ndim != 2:
        raise ValueError(f"expected (N, {width}) arrays, got {s.shape}")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(g))):
        raise ValueError("states contain NaN or infinite values")
    return np.ascontiguousarray(s), np.ascontiguousarray(g)


def _check_radius(radius: float) -> float:
    r = float(radius)
    if not (math.isfinite(r) and r > 0.0):
        raise ValueError(f"turning radius must be positive and finite, got {radius}")
    return r


def _check_params(params: DubinsAirplane) -> tuple[float, float, float]:
    if not isinstance(params, DubinsAirplane):
        raise ValueError(f"params must be a DubinsAirplane, got {type(params).__name__}")
    if params.max_turn_rate <= 0.0:
        raise ValueError("the Dubins airplane heuristic needs a non-zero turn rate")
    return params.speed, params.max_turn_rate, params.max_climb_rate


def dubins_car_lengths(starts: np.ndarray, goals: np.ndarray, radius: float) -> np.ndarray:
    """Shortest Dubins car lengths, metres.
    (N, 3), (N, 3) [x, y, phi] (either may be (3,)) -> (N,)"""
    s, g = _pairs(starts, goals, 3)
    return _car_lengths(s, g, _check_radius(radius))


def _unpack(state, width: int) -> list[float]:
    """One state as `width` finite floats (the scalar APIs skip numpy's per-call overhead)."""
    try:
        values = [float(v) for v in state]
    except (TypeError, ValueError):
        raise ValueError(f"a state must be {width} numbers, got {state!r}") from None
    if len(values) != width:
        raise ValueError(f"states must have {width} components per row, got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise ValueError("states contain NaN or infinite values")
    return values


def dubins_car_length(start: np.ndarray, goal: np.ndarray, radius: float) -> float:
    """Shortest Dubins car length in metres between poses (x, y, phi), turning radius in metres."""
    return float(dubins_car_length_nb(*_unpack(start, 3), *_unpack(goal, 3), _check_radius(radius)))


def dubins_airplane_heuristics(
    starts: np.ndarray,
    goals: np.ndarray,
    params: DubinsAirplane = DubinsAirplane(),
    admissible: bool = False,
) -> np.ndarray:
    """Algorithm 1 (or, with `admissible`, its lower-bound variant), metres.
    (N, 4), (N, 4) -> (N,)"""
    s, g = _pairs(starts, goals, 4)
    speed, turn, climb = _check_params(params)
    return _airplane(s, g, speed, turn, climb, bool(admissible))


def dubins_airplane_heuristic(
    start: np.ndarray,
    goal: np.ndarray,
    params: DubinsAirplane = DubinsAirplane(),
    admissible: bool = False,
) -> float:
    """Paper Algorithm 1 (or, with `admissible`, its lower-bound variant) between 4-D states
    (x, y, z, phi), metres."""
    speed, turn, climb = _check_params(params)
    kernel = dubins_airplane_lower_bound_nb if admissible else dubins_airplane_heuristic_nb
    return float(kernel(*_unpack(start, 4), *_unpack(goal, 4), speed, turn, climb))


def dubins_airplane_lower_bound(
    start: np.ndarray, goal: np.ndarray, params: DubinsAirplane = DubinsAirplane()
) -> float:
    """The admissible variant sqrt(max(d_xy, v t_z)^2 + dz^2) between 4-D states, metres."""
    return dubins_airplane_heuristic(start, goal, params, admissible=True)
