"""Joint trajectories in their wire form (``wmra.v1.Trajectory``), built from numpy arrays.

A segment holds one polynomial per joint, ``c0 + c1 s + ... + c5 s^5`` with ``s = t - t0``
(at most 6 coefficients). :func:`hermite` makes the C1 cubic pieces through knots with given
positions and velocities; :func:`finite_difference_velocities` gives velocities for knots
that only have positions; :func:`peak_speeds` is the largest speed of each joint along the
pieces (exact: a cubic's speed peaks at an end or at its one stationary point).
"""

from __future__ import annotations

import numpy as np

from wmra.v1 import wmra_pb2 as pb

MAX_COEFFS = 6
MAX_SEGMENTS = 1024


def cubic_hermite_coeffs(q0, q1, v0, v1, h: float) -> np.ndarray:
    """Coefficients ``(4 joints, 4)`` of the cubics from ``(q0, v0)`` to ``(q1, v1)`` in
    ``h`` seconds."""
    q0, q1, v0, v1 = (np.asarray(a, dtype=float) for a in (q0, q1, v0, v1))
    dq = q1 - q0
    c2 = (3 * dq / h - 2 * v0 - v1) / h
    c3 = (-2 * dq / h + v0 + v1) / (h * h)
    return np.stack([q0, v0, c2, c3], axis=-1)


def finite_difference_velocities(times, q) -> np.ndarray:
    """Velocities at the knots ``(times[k], q[k])``: central differences inside (the
    derivative of the parabola through three knots), zero at both ends (start and end at
    rest)."""
    t = np.asarray(times, dtype=float)
    q = np.asarray(q, dtype=float)
    v = np.zeros_like(q)
    if len(t) > 2:
        h0 = (t[1:-1] - t[:-2])[:, None]
        h1 = (t[2:] - t[1:-1])[:, None]
        d0 = (q[1:-1] - q[:-2]) / h0
        d1 = (q[2:] - q[1:-1]) / h1
        v[1:-1] = (h1 * d0 + h0 * d1) / (h0 + h1)
    return v


def segment(t0: float, duration: float, coeffs) -> pb.Segment:
    """One segment from a ``(4, n)`` coefficient array, ``n <= 6``."""
    coeffs = np.asarray(coeffs, dtype=float)
    if coeffs.shape[0] != 4 or coeffs.shape[1] > MAX_COEFFS:
        raise ValueError(f"coefficients have shape {coeffs.shape}, expected (4, <= {MAX_COEFFS})")
    if not (duration > 0 and np.isfinite(duration) and np.isfinite(coeffs).all()):
        raise ValueError(f"segment at t0 = {t0}: duration {duration} or a coefficient is bad")
    return pb.Segment(
        t0=t0,
        duration=duration,
        joints=[pb.Polynomial(coeffs=[float(c) for c in row]) for row in coeffs],
    )


def hermite(times, q, qd) -> list[pb.Segment]:
    """The C1 cubic Hermite pieces through knots ``(times[k], q[k], qd[k])`` (``q``, ``qd`` of
    shape ``(n, 4)``, ``n >= 2``). Each ``t0`` is the previous ``t0 + duration`` exactly, so
    the segments are contiguous whatever the rounding."""
    times = np.asarray(times, dtype=float)
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    out, t0 = [], float(times[0])
    for k in range(len(times) - 1):
        h = float(times[k + 1]) - t0
        out.append(segment(t0, h, cubic_hermite_coeffs(q[k], q[k + 1], qd[k], qd[k + 1], h)))
        t0 = t0 + h
    if not 1 <= len(out) <= MAX_SEGMENTS:
        raise ValueError(f"{len(out)} segments, expected 1..={MAX_SEGMENTS}")
    return out


def trajectory(segments, target_q) -> pb.Trajectory:
    """The wire trajectory: its segments and the joint target at its end."""
    return pb.Trajectory(segments=segments, target_q=[float(v) for v in target_q])


def peak_speeds(segments) -> np.ndarray:
    """Largest ``|dq/dt|`` of each joint over the segments (cubics at most)."""
    peak = np.zeros(4)
    for s in segments:
        for j, p in enumerate(s.joints):
            c = list(p.coeffs) + [0.0] * (4 - len(p.coeffs))
            if len(c) > 4:
                raise ValueError("peak_speeds handles cubics only")
            c1, c2, c3 = c[1], c[2], c[3]
            cand = [0.0, s.duration]
            if c3 != 0 and 0 < -c2 / (3 * c3) < s.duration:
                cand.append(-c2 / (3 * c3))
            peak[j] = max(peak[j], max(abs(c1 + 2 * c2 * x + 3 * c3 * x * x) for x in cand))
    return peak


def evaluate(segments, t: float) -> np.ndarray:
    """Joint position at time ``t`` (held at the ends outside the segments)."""
    if t <= segments[0].t0:
        s, x = segments[0], 0.0
    else:
        s = next((s for s in segments if t < s.t0 + s.duration), segments[-1])
        x = min(t - s.t0, s.duration)
    return np.array([np.polynomial.polynomial.polyval(x, list(p.coeffs)) for p in s.joints])
