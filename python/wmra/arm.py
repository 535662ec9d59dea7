"""The default wmra arm in numpy: geometry and limits, forward kinematics and the closed-form
inverse kinematics at a fixed track position.

A port of the Rust model for its default parameters (``crates/model/src/model.rs``,
``kinematics.rs``, ``ik/closed_form.rs``, ``ik/limits.rs``; docs/model.md). Joint order
``[theta1, theta2, theta3, y_b]`` in rad, rad, rad, m; positions in frame 0, m.

The tool position (eq. 4-6 of the paper)::

    X = c1 r,  Y = s1 r + y_b,  Z = d1 + a2 s2 + a3 s23,   r = a2 c2 + a3 c23

Inverse: with ``u = Y - y_b``, ``w = Z - d1`` the elbow angle has ``c3 = (X² + u² + w² - a2² -
a3²) / (2 a2 a3)`` (eq. 7); both signs of ``s3`` and both signs of the horizontal reach ``r =
±sqrt(X² + u²)`` (``theta1 = atan2(u, X)``, or ``+ pi`` for the flipped shoulder) solve it: four
branches. :func:`solve_near` keeps the one nearest a reference configuration, so that a path of
nearby targets stays on one branch.
"""

from __future__ import annotations

import math

import numpy as np

D1, A2, A3 = 0.10, 0.15, 0.16
"""Shoulder height above the carriage, upper arm, forearm to the tool point (m, Table 2)."""

JOINT_NAMES = ("theta1", "theta2", "theta3", "y_b")
POSITION_LIMITS = np.array(
    [[0.0, math.pi], [0.0, math.pi / 2], [math.radians(10.0), math.radians(120.0)], [0.0, 0.54]]
)
"""``[min, max]`` per joint (rad, rad, rad, m)."""
VELOCITY_LIMITS = np.array([math.pi, math.pi, math.pi, 0.5])
"""Largest joint speed (rad/s, rad/s, rad/s, m/s)."""

REACH_TOLERANCE = 1e-12
"""``|c3|`` may exceed 1 by this much (a target computed from a straight or folded arm)."""
ANGLE_TOLERANCE = 1e-12
"""An angle this close outside a limit (rad) is snapped onto it (rounding in the closed form)."""


class IkError(ValueError):
    """No solution: ``code`` is ``out_of_reach`` or ``joint_limit`` (the Rejection codes)."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


def tool_position(q) -> np.ndarray:
    """Tool position (m) of ``q`` (shape ``(4,)`` or ``(n, 4)``)."""
    q = np.asarray(q, dtype=float)
    t1, t2, t3, yb = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = A2 * np.cos(t2) + A3 * np.cos(t2 + t3)
    return np.stack(
        [np.cos(t1) * r, np.sin(t1) * r + yb, D1 + A2 * np.sin(t2) + A3 * np.sin(t2 + t3)],
        axis=-1,
    )


def wrap_near(a: float, ref: float) -> float:
    """``a + 2 k pi`` nearest ``ref``."""
    return ref + math.remainder(a - ref, math.tau)


def branches(target, y_b: float) -> np.ndarray:
    """The four closed-form solutions at track position ``y_b``, one per row, in the Rust order
    ``[shoulder & s3 >= 0, shoulder & s3 <= 0, flipped & s3 >= 0, flipped & s3 <= 0]``; limits
    not checked. Raises :class:`IkError` ``out_of_reach`` outside the annulus ``|a2 - a3| ..
    a2 + a3`` around the shoulder."""
    x, y, z = (float(v) for v in target)
    u, w = y - y_b, z - D1
    d2 = x * x + u * u + w * w
    c3 = (d2 - A2 * A2 - A3 * A3) / (2 * A2 * A3)
    if abs(c3) > 1 + REACH_TOLERANCE:
        d = math.sqrt(d2)
        raise IkError(
            "out_of_reach",
            f"distance from the shoulder {d:.6f} m is outside [{abs(A2 - A3):.6f}, "
            f"{A2 + A3:.6f}] m at y_b = {y_b:.6f} m",
        )
    c3 = min(1.0, max(-1.0, c3))
    s3_abs = math.sqrt(max(0.0, 1 - c3 * c3))
    rho = math.hypot(x, u)
    theta1 = math.atan2(u, x) if rho > 0 else 0.0
    k1 = A2 + A3 * c3
    out = np.empty((4, 4))
    for i in range(4):
        flipped, s3 = i >= 2, (s3_abs if i % 2 == 0 else -s3_abs)
        r, k2 = (-rho if flipped else rho), A3 * s3
        theta2 = math.atan2(k1 * w - k2 * r, k1 * r + k2 * w)
        out[i] = [theta1 + (math.pi if flipped else 0.0), theta2, math.atan2(s3, c3), y_b]
    return out


def solve_near(target, y_b: float, near) -> np.ndarray:
    """The solution at ``y_b`` nearest ``near`` (each angle taken modulo a turn nearest its value
    in ``near``, then the branch whose largest joint change is smallest). Raises
    :class:`IkError` ``joint_limit`` when that branch leaves a joint limit (no jump to another
    branch: the path would not be continuous), ``out_of_reach`` when there is none."""
    near = np.asarray(near, dtype=float)
    best = None
    for b in branches(target, y_b):
        q = np.array([wrap_near(b[j], near[j]) for j in range(3)] + [y_b])
        change = float(np.max(np.abs(q[:3] - near[:3])))
        if best is None or change < best[0]:
            best = (change, q)
    q = best[1]
    for j, name in enumerate(JOINT_NAMES[:3]):
        lo, hi = POSITION_LIMITS[j]
        if lo - ANGLE_TOLERANCE <= q[j] <= hi + ANGLE_TOLERANCE:
            q[j] = min(hi, max(lo, q[j]))
        else:
            raise IkError(
                "joint_limit",
                f"{name} = {q[j]:.6f} rad ({math.degrees(q[j]):.3f} deg) is outside its limits "
                f"[{lo:.6f}, {hi:.6f}] rad on the branch continuous with the start",
            )
    return q
