"""The wmra arm in numpy: geometry and limits, forward kinematics and the closed-form inverse
kinematics, for the default model and for every model file the Rust side reads.

Two layers:

- The module-level names (:data:`D1`, :data:`A2`, :data:`A3`, :data:`JOINT_NAMES`,
  :data:`POSITION_LIMITS`, :data:`VELOCITY_LIMITS`, :func:`tool_position`, :func:`branches`,
  :func:`solve_near`, :func:`wrap_near`) are the **default model** on the paper's straight
  track, joint order ``[theta1, theta2, theta3, y_b]`` (rad, rad, rad, m).
- :class:`Arm` (alias :data:`Model`) is **any model file**: ``Arm.load(path)`` /
  ``Arm.from_toml_str(text)`` read ``[geometry]``, ``[limits]``, ``[bodies]``, ``gravity``,
  ``[track]`` (lines and arcs, the track round the chair) and ``[rail]`` (the vertical rail,
  5 DOF) with the semantics, units, defaults and refusals of the Rust loader
  (``crates/model/src/model.rs`` ``ModelConfig``/``validate``, ``crates/model/src/chain/mod.rs``
  ``Chain::from_toml_str``/``Chain::new``, ``crates/model/src/track.rs`` ``Track::new``;
  docs/model.md). ``Arm.load()`` is the default model.

A port of the Rust model (``kinematics.rs``, ``ik/closed_form.rs``, ``ik/limits.rs``,
``chain/mod.rs``, ``chain/ik.rs``). The forward kinematics evaluates the Rust formulas in the
Rust order with the same libm (``math``, not numpy's own sin/cos), so it agrees with
``wmra model`` bit for bit on the same platform.

The tool position on the straight track (eq. 4-6 of the paper)::

    X = c1 r,  Y = s1 r + y_b,  Z = d1 + a2 s2 + a3 s23,   r = a2 c2 + a3 c23

and on a ``[track]`` / with a ``[rail]`` the same arm at ``y_b = 0`` in the base frame
``0T_B(s, z_b) = D(P(s) + z_b z0) Rz(phi(s))`` (the carriage's axes turn with the track's
tangent: ``x_B = (cos phi, sin phi)`` is the right-hand normal of the direction of travel).

Inverse: with ``u = Y - y_b``, ``w = Z - d1`` the elbow angle has ``c3 = (X² + u² + w² - a2² -
a3²) / (2 a2 a3)`` (eq. 7); both signs of ``s3`` and both signs of the horizontal reach ``r =
±sqrt(X² + u²)`` (``theta1 = atan2(u, X)``, or ``+ pi`` for the flipped shoulder) solve it: four
branches. :func:`solve_near` keeps the one nearest a reference configuration, so that a path of
nearby targets stays on one branch. :meth:`Arm.solve` at a held base is the Rust ``ik`` with
``"policy": "fixed"`` (the in-limit branch with the largest margin); with the base left free it
searches the track (and the rail), see :meth:`Arm.solve`.
"""

from __future__ import annotations

import math
import sys
from typing import NamedTuple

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


# ---------------------------------------------------------------------------------------------
# Model files: the arm on any track, with an optional rail.
# ---------------------------------------------------------------------------------------------

try:  # Python >= 3.11; only Arm.load / Arm.from_toml_str need it.
    import tomllib as _tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    _tomllib = None

_DEG = math.pi / 180.0
"""Rust's ``std::f64::consts::PI / 180.0`` (the loader's ``deg``, and ``f64::to_radians``)."""
_TAU = 2.0 * math.pi
_FRAC_PI_2 = math.pi / 2.0

JOIN_TOLERANCE = 1e-9
"""How far (m) and how much turned (rad) a track piece may start from the previous one's end
(``track::JOIN_TOLERANCE``)."""
TRACK_TOLERANCE = 1e-12
"""Bisection resolution (m) of a searched base coordinate's boundary (``ik::TRACK_TOLERANCE``)."""
CHAIN_JOINT_NAMES = ("theta1", "theta2", "theta3", "s", "z_b")
"""The joint names on a ``[track]`` or with a ``[rail]`` (``chain::CHAIN_JOINT_NAMES``; the
straight track without a rail keeps :data:`JOINT_NAMES`)."""

_BODY_NAMES = ("carriage", "turntable", "upper_arm", "forearm", "payload")
_INERTIA_KEYS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")


class ModelError(ValueError):
    """A model file refused. ``field`` is the dotted name of the offending entry (e.g.
    ``geometry.a2``, ``track.segment[2].radius``, ``rail.z_m``; ``None`` for a TOML syntax
    error); the message names the field and the bound, as the Rust loader's does."""

    def __init__(self, field, message: str):
        super().__init__(message)
        self.field = field


def _fmt(v: float) -> str:
    """A float as Rust's ``{}`` prints it (no exponent; ``NaN``, ``inf``)."""
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return np.format_float_positional(v, trim="-")


def _invalid(field: str, value: float, bound: str) -> ModelError:
    return ModelError(field, f"{field} = {_fmt(value)} is invalid: must be {bound}")


def _empty_range(field: str, lo: float, hi: float) -> ModelError:
    return ModelError(field, f"{field}: lower bound {_fmt(lo)} must be < upper bound {_fmt(hi)}")


def _finite(field: str, v: float) -> float:
    if not math.isfinite(v):
        raise _invalid(field, v, "finite")
    return v


def _positive(field: str, v: float) -> float:
    _finite(field, v)
    if not v > 0.0:
        raise _invalid(field, v, "> 0")
    return v


# --- the TOML layout (serde's types, `deny_unknown_fields`) -----------------------------------

def _number(field: str, v) -> float:
    # serde's f64 takes TOML floats and integers (inf and nan included), not booleans.
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ModelError(field, f"{field}: invalid type {type(v).__name__} {v!r}, expected a "
                                f"number (model config)")
    return float(v)


def _numbers(field: str, v, n: int) -> tuple:
    if not isinstance(v, list):
        raise ModelError(field, f"{field}: invalid type {type(v).__name__} {v!r}, expected an "
                                f"array of {n} numbers (model config)")
    if len(v) != n:
        raise ModelError(field, f"{field}: invalid length {len(v)}, expected an array of "
                                f"length {n} (model config)")
    return tuple(_number(f"{field}[{i}]", x) for i, x in enumerate(v))


def _fields(field: str, v, allowed, required=()) -> dict:
    """``v`` as a table of ``allowed`` keys, with ``required`` present (an unknown key is an
    error, as ``#[serde(deny_unknown_fields)]``)."""
    if not isinstance(v, dict):
        raise ModelError(field, f"{field}: invalid type {type(v).__name__} {v!r}, expected a "
                                f"table (model config)")
    for k in v:
        if k not in allowed:
            name = f"{field}.{k}" if field else k
            raise ModelError(name, f"{name}: unknown field `{k}`, expected one of "
                                   f"{', '.join(f'`{a}`' for a in allowed)} (model config)")
    for k in required:
        if k not in v:
            name = f"{field}.{k}" if field else k
            raise ModelError(name, f"{name}: missing field `{k}` (model config)")
    return v


class RigidBody(NamedTuple):
    """Mass (kg), centre of mass in the body's frame (m), inertia about the centre of mass
    ``[ixx, iyy, izz, ixy, ixz, iyz]`` (kg·m²), as ``model::RigidBody``."""

    mass: float
    com: tuple
    inertia: tuple

    @staticmethod
    def solid_box(mass: float, com, size) -> "RigidBody":
        x, y, z = size
        k = mass / 12.0
        return RigidBody(mass, tuple(com),
                         (k * (y * y + z * z), k * (x * x + z * z), k * (x * x + y * y),
                          0.0, 0.0, 0.0))


def _body(field: str, v) -> RigidBody:
    t = _fields(field, v, ("mass", "com", "inertia"), ("mass", "com", "inertia"))
    return RigidBody(_number(f"{field}.mass", t["mass"]), _numbers(f"{field}.com", t["com"], 3),
                     _numbers(f"{field}.inertia", t["inertia"], 6))


def _validate_body(name: str, b: RigidBody) -> None:
    """``model::validate_body``: mass > 0, finite, diagonal >= 0, principal moments >= 0 and
    obeying the triangle inequality (to 1e-12 of the largest)."""
    _positive(f"{name}.mass", b.mass)
    for i, c in enumerate(b.com):
        _finite(f"{name}.com[{i}]", c)
    for k, v in zip(_INERTIA_KEYS, b.inertia):
        _finite(f"{name}.inertia.{k}", v)
    for k, v in zip(_INERTIA_KEYS[:3], b.inertia[:3]):
        if v < 0.0:
            raise _invalid(f"{name}.inertia.{k}", v, ">= 0")
    ixx, iyy, izz, ixy, ixz, iyz = b.inertia
    eig = np.linalg.eigvalsh(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    scale = max(float(np.max(np.abs(eig))), sys.float_info.min)
    tol = 1e-12 * scale
    total = float(np.sum(eig))
    for i, e in enumerate(float(x) for x in eig):
        if e < -tol:
            raise _invalid(f"{name}.inertia (principal moment {i})", e,
                           ">= 0 (the tensor must be positive semi-definite)")
        others = total - e
        if e > others + tol:
            raise _invalid(f"{name}.inertia (principal moment {i})", e,
                           f"<= {_fmt(others)} (sum of the other two principal moments: "
                           f"triangle inequality)")


def _default_bodies() -> dict:
    """``ModelParams::default().bodies`` (docs/model.md)."""
    return {
        "carriage": RigidBody.solid_box(0.5, (0.0, 0.0, -0.02), (0.10, 0.08, 0.04)),
        "turntable": RigidBody.solid_box(0.45, (0.0, 0.0, -0.05), (0.12, 0.12, 0.10)),
        "upper_arm": RigidBody.solid_box(0.12, (0.075, 0.0, 0.0), (0.15, 0.03, 0.03)),
        "forearm": RigidBody.solid_box(0.10, (0.08, 0.0, 0.0), (0.16, 0.03, 0.03)),
        "payload": None,
    }


def _default_slider() -> RigidBody:
    return RigidBody.solid_box(0.3, (0.0, 0.0, -0.02), (0.08, 0.08, 0.04))


# --- the track ------------------------------------------------------------------------------

class TrackPoint(NamedTuple):
    """The carriage at one arc length: position ``(x, y)`` in frame 0's plane (m) and its yaw
    ``phi`` as ``cos_phi``, ``sin_phi`` (``x_B = (cos phi, sin phi)``)."""

    x: float
    y: float
    cos_phi: float
    sin_phi: float


def _rem_euclid(a: float, b: float) -> float:
    """Rust's ``f64::rem_euclid`` (``b > 0``)."""
    r = math.fmod(a, b)
    return r + abs(b) if r < 0.0 else r


def _wrap(a: float) -> float:
    """``track::wrap``: into ``(-pi, pi]``."""
    x = _rem_euclid(a + math.pi, _TAU) - math.pi
    return math.pi if x == -math.pi else x


class Line:
    """A straight piece (``track::Piece::Line``): from ``start``, ``x_B`` at yaw ``phi``."""

    __slots__ = ("s0", "length", "start", "cos_phi", "sin_phi")
    kind = "line"

    def __init__(self, s0, length, start, cos_phi, sin_phi):
        self.s0, self.length, self.start = s0, length, start
        self.cos_phi, self.sin_phi = cos_phi, sin_phi

    def at(self, s: float) -> TrackPoint:
        d = s - self.s0
        return TrackPoint(self.start[0] - self.sin_phi * d, self.start[1] + self.cos_phi * d,
                          self.cos_phi, self.sin_phi)

    def curvature(self, s: float) -> float:
        return 0.0


class Arc:
    """A circular piece (``track::Piece::Arc``): round ``center`` of ``radius`` from the polar
    angle ``alpha0`` (rad), ``sign`` +1 counter-clockwise, -1 clockwise."""

    __slots__ = ("s0", "length", "center", "radius", "alpha0", "sign")
    kind = "arc"

    def __init__(self, s0, length, center, radius, alpha0, sign):
        self.s0, self.length, self.center = s0, length, center
        self.radius, self.alpha0, self.sign = radius, alpha0, sign

    def at(self, s: float) -> TrackPoint:
        alpha = self.alpha0 + self.sign * (s - self.s0) / self.radius
        sa, ca = math.sin(alpha), math.cos(alpha)
        return TrackPoint(self.center[0] + self.radius * ca, self.center[1] + self.radius * sa,
                          self.sign * ca, self.sign * sa)

    def curvature(self, s: float) -> float:
        return self.sign / self.radius


def _phi(p: TrackPoint) -> float:
    return math.atan2(p.sin_phi, p.cos_phi)


class Track:
    """The track as a path of :class:`Line` and :class:`Arc` pieces by arc length ``s``
    (``track::Track``). ``at(s)`` extends the first and last pieces beyond ``[0, length]``."""

    def __init__(self, pieces, length: float, straight_y: bool):
        self.pieces = tuple(pieces)
        self.length = length
        """Total arc length L, m (``inf`` for the default straight track)."""
        self.is_straight_y = straight_y
        """The straight track through the origin along +y0 (``s = y_b``, eq. 2)."""

    @staticmethod
    def straight() -> "Track":
        """The default: the unbounded line through the origin along +y0, ``s = y_b``."""
        return Track([Line(0.0, math.inf, (0.0, 0.0), 1.0, 0.0)], math.inf, True)

    def piece_index(self, s: float) -> int:
        """The first piece whose end is ``>= s`` (the first or last outside ``[0, L]``)."""
        n, i = len(self.pieces), 0
        while i + 1 < n and s > self.pieces[i].s0 + self.pieces[i].length:
            i += 1
        return i

    def at(self, s: float) -> TrackPoint:
        """``(x, y, cos_phi, sin_phi)`` of the carriage at arc length ``s`` (m)."""
        return self.pieces[self.piece_index(s)].at(s)

    def curvature(self, s: float) -> float:
        """Signed curvature at ``s``, 1/m (0 on a line, > 0 turning left)."""
        return self.pieces[self.piece_index(s)].curvature(s)

    @staticmethod
    def from_config(segments) -> "Track":
        """Validate the ``[[track.segment]]`` list (already parsed: dicts of floats), as
        ``Track::new``: errors name ``track.segment[i]`` and the bound."""
        if not segments:
            raise _invalid("track.segment (count)", 0.0, ">= 1 (a track needs a piece)")
        pieces, s0 = [], 0.0
        for i, seg in enumerate(segments):
            def f(name, i=i):
                return f"track.segment[{i}].{name}"
            if seg["kind"] == "line":
                a = (_finite(f("from[0]"), seg["from"][0]), _finite(f("from[1]"), seg["from"][1]))
                b = (_finite(f("to[0]"), seg["to"][0]), _finite(f("to[1]"), seg["to"][1]))
                dx, dy = b[0] - a[0], b[1] - a[1]
                length = math.sqrt(dx * dx + dy * dy)
                if length <= JOIN_TOLERANCE:
                    raise _invalid(f("to (length)"), length, "> 1e-9 m (from and to must differ)")
                tx, ty = dx / length, dy / length
                piece = Line(s0, length, a, ty, 0.0 - tx)
            else:
                c = (_finite(f("center[0]"), seg["center"][0]),
                     _finite(f("center[1]"), seg["center"][1]))
                r = _finite(f("radius"), seg["radius"])
                if r <= 0.0:
                    raise _invalid(f("radius"), r, "> 0 m")
                start = _finite(f("from_deg"), seg["from_deg"])
                sweep = _finite(f("sweep_deg"), seg["sweep_deg"])
                if sweep == 0.0 or abs(sweep) > 360.0:
                    raise _invalid(f("sweep_deg"), sweep, "0 < |sweep_deg| <= 360")
                piece = Arc(s0, r * (abs(sweep) * _DEG), c, r, start * _DEG,
                            1.0 if sweep > 0.0 else -1.0)
            if pieces:
                prev = pieces[-1]
                end = prev.at(prev.s0 + prev.length)
                st = piece.at(piece.s0)
                gx, gy = st.x - end.x, st.y - end.y
                gap = math.sqrt(gx * gx + gy * gy)
                if gap > JOIN_TOLERANCE:
                    raise _invalid(
                        f"track.segment[{i}] start ({st.x:.9f}, {st.y:.9f}) m: distance from the "
                        f"end ({end.x:.9f}, {end.y:.9f}) m of track.segment[{i - 1}]", gap,
                        "<= 1e-9 m (the chain must be continuous)")
                turn = _wrap((_phi(st) + _FRAC_PI_2) - (_phi(end) + _FRAC_PI_2))
                if abs(turn) > JOIN_TOLERANCE:
                    raise _invalid(
                        f"track.segment[{i}] start heading: angle (deg) to the end tangent of "
                        f"track.segment[{i - 1}]", turn * (180.0 / math.pi),
                        "|angle| <= 1e-9 rad (G1: each piece starts tangent to the previous one)")
            s0 += piece.length
            pieces.append(piece)
        p = pieces[0]
        straight = (len(pieces) == 1 and p.kind == "line" and p.start[0] == 0.0
                    and p.start[1] == 0.0 and p.cos_phi == 1.0 and p.sin_phi == 0.0)
        return Track(pieces, s0, straight)


def _segment(field: str, v) -> dict:
    t = _fields(field, v, ("kind", "from", "to", "center", "radius", "from_deg", "sweep_deg"))
    if "kind" not in t:
        raise ModelError(f"{field}.kind", f"{field}.kind: missing field `kind` (model config)")
    kind = t["kind"]
    if kind == "line":
        keys = ("kind", "from", "to")
        _fields(field, t, keys, keys)
        return {"kind": "line", "from": _numbers(f"{field}.from", t["from"], 2),
                "to": _numbers(f"{field}.to", t["to"], 2)}
    if kind == "arc":
        keys = ("kind", "center", "radius", "from_deg", "sweep_deg")
        _fields(field, t, keys, keys)
        return {"kind": "arc", "center": _numbers(f"{field}.center", t["center"], 2),
                "radius": _number(f"{field}.radius", t["radius"]),
                "from_deg": _number(f"{field}.from_deg", t["from_deg"]),
                "sweep_deg": _number(f"{field}.sweep_deg", t["sweep_deg"])}
    raise ModelError(f"{field}.kind", f"{field}.kind: unknown variant {kind!r}, expected `line` "
                                      f"or `arc` (model config)")


class Rail(NamedTuple):
    """The vertical rail (``chain::Rail``): ``z_b`` range (m), speed (m/s), effort (N), the
    slider's body (frame B)."""

    range: tuple
    velocity: float
    effort: float
    slider: RigidBody


# --- the model ------------------------------------------------------------------------------

class Arm:
    """One model: the arm (geometry, limits, bodies, gravity) on its track, with an optional
    rail; ``Chain`` of ``crates/model/src/chain/mod.rs``. Immutable by convention.

    Attributes: ``d1``, ``a2``, ``a3`` (m); ``dof`` (4, or 5 with a rail); ``joint_names``;
    ``position_limits`` (``(dof, 2)``: rad, rad, rad, m[, m]); ``velocity_limits`` and
    ``effort_limits`` (``(dof,)``); ``track`` (:class:`Track`; the range of ``s`` is
    ``position_limits[3]``); ``rail`` (:class:`Rail` or ``None``); ``bodies`` (name ->
    :class:`RigidBody` or ``None`` for an absent payload); ``gravity`` (m/s², frame 0).
    """

    def __init__(self, *, d1, a2, a3, arm_limits, velocity, effort, bodies, gravity, track,
                 rail):
        self.d1, self.a2, self.a3 = d1, a2, a3
        self._arm_limits = tuple(tuple(r) for r in arm_limits)  # the model's 4 ranges, SI
        self.track = track
        self.rail = rail
        self.bodies = dict(bodies)
        self.gravity = tuple(gravity)
        self.is_straight = track.is_straight_y and rail is None
        """The straight track through the origin along +y0 without a rail: the 4-DOF closed
        forms, joint ``y_b``."""
        self.dof = 5 if rail is not None else 4
        self.joint_names = JOINT_NAMES if self.is_straight else CHAIN_JOINT_NAMES[:self.dof]
        lim = list(self._arm_limits) + ([rail.range] if rail is not None else [])
        self.position_limits = np.array(lim, dtype=float)
        self.velocity_limits = np.array(
            list(velocity) + ([rail.velocity] if rail is not None else []), dtype=float)
        self.effort_limits = np.array(
            list(effort) + ([rail.effort] if rail is not None else []), dtype=float)

    def __repr__(self):
        return (f"Arm(dof={self.dof}, joint_names={self.joint_names}, d1={self.d1}, "
                f"a2={self.a2}, a3={self.a3}, track_length={self.track.length})")

    # --- loading ------------------------------------------------------------------------

    @classmethod
    def load(cls, path=None) -> "Arm":
        """The model of the TOML file ``path``, or the default model (the straight 0.54 m
        track, no rail) when ``path`` is ``None`` (``Chain::from_optional_file``)."""
        if path is None:
            return cls.from_toml_str("")
        with open(path, encoding="utf-8") as f:
            return cls.from_toml_str(f.read())

    @classmethod
    def from_toml_str(cls, text: str) -> "Arm":
        """Parse and validate a model file's text (``Chain::from_toml_str``). Every section is
        optional; what is left out keeps the default. Units as in the file format: lengths m,
        ``limits.theta*_deg`` degrees, ``limits.track_m`` m, ``velocity`` rad/s and m/s,
        ``track.segment`` m and degrees, ``rail.z_m`` m. Raises :class:`ModelError` (a
        ``ValueError``) naming the field: an unknown key, a wrong type or length, a missing
        required key, or a value outside its bound."""
        if _tomllib is None:  # pragma: no cover
            raise RuntimeError("wmra.arm.Arm.from_toml_str needs Python >= 3.11 (tomllib)")
        try:
            table = _tomllib.loads(text)
        except _tomllib.TOMLDecodeError as e:
            raise ModelError(None, f"model config: {e}") from None
        # Chain::from_toml_str: [track], then [rail], then the model's own fields.
        segments = None
        if "track" in table:
            t = _fields("track", table.pop("track"), ("segment",), ("segment",))
            if not isinstance(t["segment"], list):
                raise ModelError("track.segment", "track.segment: invalid type, expected an "
                                                  "array of tables (model config)")
            segments = [_segment(f"track.segment[{i}]", s) for i, s in enumerate(t["segment"])]
        rail_cfg = None
        if "rail" in table:
            r = _fields("rail", table.pop("rail"), ("z_m", "velocity", "effort", "slider"),
                        ("z_m",))
            rail_cfg = {
                "z_m": _numbers("rail.z_m", r["z_m"], 2),
                "velocity": _number("rail.velocity", r["velocity"]) if "velocity" in r else None,
                "effort": _number("rail.effort", r["effort"]) if "effort" in r else None,
                "slider": _body("rail.slider", r["slider"]) if "slider" in r else None,
            }
        _fields("", table, ("geometry", "limits", "bodies", "gravity"))

        # ModelConfig::into_params: the file over the defaults, degrees to radians.
        d1, a2, a3 = D1, A2, A3
        if "geometry" in table:
            g = _fields("geometry", table["geometry"], ("d1", "a2", "a3"), ("d1", "a2", "a3"))
            d1, a2, a3 = (_number(f"geometry.{k}", g[k]) for k in ("d1", "a2", "a3"))
        deg = _DEG
        pos = [(0.0, 180.0 * deg), (0.0, 90.0 * deg), (10.0 * deg, 120.0 * deg), (0.0, 0.54)]
        velocity = (math.pi, math.pi, math.pi, 0.5)
        effort = (5.0, 10.0, 5.0, 50.0)
        track_m = None
        if "limits" in table:
            keys = ("theta1_deg", "theta2_deg", "theta3_deg", "track_m", "velocity", "effort")
            lim = _fields("limits", table["limits"], keys)
            for j, k in enumerate(keys[:3]):
                if k in lim:
                    lo, hi = _numbers(f"limits.{k}", lim[k], 2)
                    pos[j] = (lo * deg, hi * deg)
            if "track_m" in lim:
                track_m = _numbers("limits.track_m", lim["track_m"], 2)
                pos[3] = track_m
            if "velocity" in lim:
                velocity = _numbers("limits.velocity", lim["velocity"], 4)
            if "effort" in lim:
                effort = _numbers("limits.effort", lim["effort"], 4)
        bodies = _default_bodies()
        if "bodies" in table:
            b = _fields("bodies", table["bodies"], _BODY_NAMES)
            for k in _BODY_NAMES:
                if k in b:
                    bodies[k] = _body(f"bodies.{k}", b[k])
        gravity = (0.0, 0.0, -9.81)
        if "gravity" in table:
            gravity = _numbers("gravity", table["gravity"], 3)

        # Chain::new: the track (and limits.track_m against it), the model, the rail.
        if segments is None:
            track = Track.straight()
        else:
            track = Track.from_config(segments)
            length = track.length
            if track_m is not None:
                lo, hi = track_m
                if math.isnan(lo) or lo < 0.0:
                    raise _invalid("limits.track_m[0]", lo, ">= 0 (the track starts at s = 0)")
                if math.isnan(hi) or hi > length + JOIN_TOLERANCE:
                    raise _invalid("limits.track_m[1]", hi,
                                   f"<= {length:.9f} m (the track's length L)")
            else:
                pos[3] = (0.0, length)
        _validate_model(d1, a2, a3, pos, velocity, effort, bodies, gravity)
        rail = None
        if rail_cfg is not None:
            lo, hi = rail_cfg["z_m"]
            for i, v in enumerate((lo, hi)):
                if not math.isfinite(v):
                    raise _invalid(f"rail.z_m[{i}]", v, "finite")
            if lo >= hi:
                raise _empty_range("rail.z_m", lo, hi)
            rv = 0.3 if rail_cfg["velocity"] is None else rail_cfg["velocity"]
            re = 50.0 if rail_cfg["effort"] is None else rail_cfg["effort"]
            if not (math.isfinite(rv) and rv > 0.0):
                raise _invalid("rail.velocity", rv, "> 0")
            if not (math.isfinite(re) and re > 0.0):
                raise _invalid("rail.effort", re, "> 0")
            slider = rail_cfg["slider"] or _default_slider()
            _validate_body("rail.slider", slider)
            rail = Rail((lo, hi), rv, re, slider)
        return cls(d1=d1, a2=a2, a3=a3, arm_limits=pos, velocity=velocity, effort=effort,
                   bodies=bodies, gravity=gravity, track=track, rail=rail)

    # --- forward kinematics -------------------------------------------------------------

    def _q(self, q) -> list:
        q = [float(v) for v in q]
        if len(q) != self.dof:
            raise ValueError(f"q has {len(q)} entries: must have {self.dof} (the model's DOF "
                             f"count)")
        for i, v in enumerate(q):
            if not math.isfinite(v):
                raise ValueError(f"q[{i}] = {v} is not finite")
        return q

    def _arm_position(self, t1, t2, t3, y_b):
        """``kinematics::tool_position`` (eq. 4-6), Rust's operation order."""
        s1, c1 = math.sin(t1), math.cos(t1)
        s2, c2 = math.sin(t2), math.cos(t2)
        t23 = t2 + t3
        s23, c23 = math.sin(t23), math.cos(t23)
        reach = self.a2 * c2 + self.a3 * c23
        return (c1 * reach, s1 * reach + y_b, self.d1 + self.a2 * s2 + self.a3 * s23)

    def _tool(self, q) -> tuple:
        """``Chain::tool_position`` of one validated ``q``."""
        if self.is_straight:
            return self._arm_position(q[0], q[1], q[2], q[3])
        t = self.track.at(q[3])
        px, py, pz = self._arm_position(q[0], q[1], q[2], 0.0)
        zb = q[4] if self.rail is not None else 0.0
        return (t.x + t.cos_phi * px - t.sin_phi * py,
                t.y + t.sin_phi * px + t.cos_phi * py,
                zb + pz)

    def tool_position(self, q) -> np.ndarray:
        """Tool position in frame 0 (m) of ``q`` (shape ``(dof,)`` or ``(n, dof)``): the arm's
        eq. 4-6 at ``y_b = 0`` in the base frame at ``(s, z_b)``, ``Chain::tool_position``."""
        a = np.asarray(q, dtype=float)
        if a.ndim == 1:
            return np.array(self._tool(self._q(a)))
        return np.array([self._tool(self._q(row)) for row in a.reshape(-1, a.shape[-1])]
                        ).reshape(a.shape[:-1] + (3,))

    def base_transform(self, s: float, z_b: float = 0.0) -> np.ndarray:
        """``0T_B(s, z_b)`` as a 4x4 homogeneous matrix (``Chain::base_frame``: the yaw as
        nalgebra's unit quaternion gives it). On the straight track without a rail, ``Dy(s)``."""
        t = self.track.at(s)
        half = math.atan2(t.sin_phi, t.cos_phi) / 2.0
        w, k = math.cos(half), 1.0 * math.sin(half)
        i = j = 0.0 * math.sin(half)
        ww, ii, jj, kk = w * w, i * i, j * j, k * k
        ij, wk, wj = i * j * 2.0, w * k * 2.0, w * j * 2.0
        ik, jk, wi = i * k * 2.0, j * k * 2.0, w * i * 2.0
        z = z_b if self.rail is not None else 0.0
        return np.array([
            [ww + ii - jj - kk, ij - wk, wj + ik, t.x],
            [wk + ij, ww - ii + jj - kk, jk - wi, t.y],
            [ik - wj, wi + jk, ww - ii - jj + kk, z],
            [0.0, 0.0, 0.0, 1.0],
        ])

    def tool_transform(self, q) -> np.ndarray:
        """The tool frame 4 in frame 0, 4x4 (``Chain::tool_transform``): rotation of frame 3,
        origin :meth:`tool_position`."""
        q = self._q(q)
        t1, t2, t3 = q[0], q[1], q[2]
        s1, c1 = math.sin(t1), math.cos(t1)
        s23, c23 = math.sin(t2 + t3), math.cos(t2 + t3)
        p = self._arm_position(t1, t2, t3, q[3] if self.is_straight else 0.0)
        arm = [[c1 * c23, -c1 * s23, s1, p[0]], [s1 * c23, -s1 * s23, -c1, p[1]],
               [s23, c23, 0.0, p[2]], [0.0, 0.0, 0.0, 1.0]]
        if self.is_straight:
            return np.array(arm)
        b = self.base_transform(q[3], q[4] if self.rail is not None else 0.0).tolist()
        out = np.empty((4, 4))
        for r in range(4):
            for c in range(4):
                acc = b[r][0] * arm[0][c]
                for m in range(1, 4):
                    acc = b[r][m] * arm[m][c] + acc
                out[r, c] = acc
        return out

    # --- inverse kinematics at a held base ----------------------------------------------

    def local(self, target, s: float, z_b: float = 0.0) -> tuple:
        """The target in the base frame at ``(s, z_b)`` (``chain::ik::local``; on the straight
        track without a rail, ``(X, Y - s, Z)``)."""
        x, y, z = (float(v) for v in target)
        if self.is_straight:
            return (x, y - s, z)
        t = self.track.at(s)
        dx, dy = x - t.x, y - t.y
        zb = z_b if self.rail is not None else 0.0
        return (t.cos_phi * dx + t.sin_phi * dy, -t.sin_phi * dx + t.cos_phi * dy, z - zb)

    def _arm_branches(self, x, u, z):
        """``ik::branches`` at ``y_b = 0`` of the base-frame target ``(x, u, z)``: four
        ``(theta1, theta2, theta3)`` (normalised into ``(-pi, pi]``), or ``None`` with ``(d2,
        c3)`` out of reach."""
        a2, a3 = self.a2, self.a3
        w = z - self.d1
        d2 = x * x + u * u + w * w
        c3 = (d2 - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
        if not abs(c3) <= 1.0 + REACH_TOLERANCE:
            return None, d2
        c3 = min(1.0, max(-1.0, c3))
        s3_abs = math.sqrt(max(1.0 - c3 * c3, 0.0))
        rho2 = x * x + u * u
        rho = math.sqrt(rho2)
        if rho2 == 0.0:
            lo, hi = self._arm_limits[0]
            theta1 = min(hi, max(lo, 0.0))
        else:
            theta1 = math.atan2(u, x)
        k1 = a2 + a3 * c3
        out = []
        for i in range(4):
            flipped = i >= 2
            s3 = s3_abs if i % 2 == 0 else -s3_abs
            r = -rho if flipped else rho
            k2 = a3 * s3
            theta2 = math.atan2(k1 * w - k2 * r, k1 * r + k2 * w)
            theta3 = math.atan2(s3, c3)
            t1 = theta1 + math.pi if flipped else theta1
            out.append((_normalize_angle(t1), _normalize_angle(theta2), _normalize_angle(theta3)))
        return out, d2

    def _out_of_reach(self, d2: float, where: str) -> IkError:
        distance = math.sqrt(d2)
        lo, hi = abs(self.a2 - self.a3), self.a2 + self.a3
        by = distance - hi if distance > hi else lo - distance
        return IkError("out_of_reach",
                       f"target is {distance:.6f} m from the shoulder, outside the reachable "
                       f"annulus [{lo:.6f}, {hi:.6f}] m by {by:.6f} m ({by * 1e3:.3f} mm){where}")

    def _select(self, lx, ly, lz, limits: bool):
        """``ik::closed_form::select``: the in-limit branch with the largest margin (ties: the
        lower index), else the error of the branch whose worst joint misses least."""
        all_, d2 = self._arm_branches(lx, ly, lz)
        if all_ is None:
            return None, ("reach", d2)
        if not limits:
            return all_[0], None
        best = nearest = None
        for b in all_:
            fitted, margin, worst = [], math.inf, None
            for j in range(3):
                ok, value, m = _fit_angle(b[j], self._arm_limits[j])
                if ok:
                    fitted.append(value)
                    margin = min(margin, m)
                elif worst is None or m > worst[2]:
                    worst = (j, value, m)
            if worst is None:
                if best is None or margin > best[0]:
                    best = (margin, tuple(fitted))
            elif nearest is None or worst[2] < nearest[2]:
                nearest = worst
        if best is not None:
            return best[1], None
        return None, ("limit", nearest)

    def _joint_limit(self, miss, where: str) -> IkError:
        j, value, m = miss
        lo, hi = self._arm_limits[j]
        r2d = 180.0 / math.pi
        return IkError("joint_limit",
                       f"{JOINT_NAMES[j]} = {value:.6f} rad ({value * r2d:.3f} deg) is outside "
                       f"its limits [{lo:.6f}, {hi:.6f}] rad ([{lo * r2d:.3f}, {hi * r2d:.3f}] "
                       f"deg) by {m:.6f} rad ({m * r2d:.3f} deg){where}")

    def branches(self, target, s: float, z_b: float = 0.0) -> np.ndarray:
        """The four closed-form solutions with the base at ``(s, z_b)`` (``z_b`` ignored
        without a rail), one per row of ``dof`` entries, in the Rust order ``[shoulder & s3 >=
        0, shoulder & s3 <= 0, flipped & s3 >= 0, flipped & s3 <= 0]``, angles in ``(-pi,
        pi]``; limits not checked. Raises :class:`IkError` ``out_of_reach``."""
        lx, ly, lz = self.local(target, s, z_b)
        all_, d2 = self._arm_branches(lx, ly, lz)
        if all_ is None:
            raise self._out_of_reach(d2, f" at {self.joint_names[3]} = {s:.6f} m")
        tail = [s] + ([z_b] if self.rail is not None else [])
        return np.array([list(b) + tail for b in all_])

    def _solve_at(self, target, s: float, z: float, limits: bool):
        """The closed form at ``(s, z)`` without range checks: ``(q, None)`` or ``(None,
        failure)``."""
        lx, ly, lz = self.local(target, s, z)
        arm, fail = self._select(lx, ly, lz, limits)
        if arm is None:
            return None, fail
        return np.array(list(arm) + [s] + ([z] if self.rail is not None else [])), None

    def _ok(self, target, s: float, z: float, limits: bool) -> bool:
        return self._solve_at(target, s, z, limits)[0] is not None

    def _raise(self, fail, where: str):
        if fail[0] == "reach":
            raise self._out_of_reach(fail[1], where)
        raise self._joint_limit(fail[1], where)

    # --- inverse kinematics with the policy -----------------------------------------------

    def solve(self, target, s=None, z_b=None, *, near=None, limits: bool = True,
              s_step: float = 1e-3, z_step: float = 5e-3) -> np.ndarray:
        """A configuration (``dof`` entries) whose tool position is ``target`` (m, frame 0).

        **Held base** (``s`` given, and ``z_b`` given on a model with a rail): the closed form
        in the base frame at ``(s, z_b)``, the in-limit branch with the largest margin (ties:
        the lower branch index) -- exactly the Rust ``ik`` with ``"track": s, "rail": z_b``
        (``"policy": "fixed"``), angles the representatives inside the limits. With ``limits``
        the base must be in range: ``s`` outside ``position_limits[3]`` raises :class:`IkError`
        ``track``, ``z_b`` off the rail ``rail``.

        **Searched base** (``s`` and/or, with a rail, ``z_b`` left ``None``): the Rust
        ``"policy": "nearest"`` on grids. Stay at the reference ``near = (s_ref, z_ref)`` (a held
        coordinate replaces its entry; clamped into range) if the target is solved there.
        Otherwise the searched coordinates run over a uniform grid of their range (steps at most
        ``s_step``, ``z_step`` m, both ends included; feasibility vectorised in numpy), the
        feasible grid point nearest the reference (Euclidean in ``(s, z_b)``) is verified with
        the closed form and moved by bisection along the segment towards the reference to the
        feasible boundary (:data:`TRACK_TOLERANCE`). With both ``s`` and ``z_b`` searched this is
        refined as the Rust 5-DOF search is: for a given ``s`` the nearest feasible ``z_b`` (a
        ten times finer rail grid, then bisection), over every grid column that can still beat
        the best, then golden section on ``s`` over the neighbouring grid steps to 1e-9 m.
        Default reference: ``s_ref`` = the target's ``y`` clamped into the track on the straight
        track (the Rust default), else the grid ``s`` whose track point is horizontally nearest
        the target; ``z_ref`` = 0 clamped into the rail. A feasible region that no grid point
        falls in can be missed: the result is then farther from the reference than the nearest
        base, or an error where one exists. Measured against ``wmra model``
        (``python/tests/test_arm_models.py``): at 4 DOF the same base as Rust's exact search to
        ~1e-12 m; at 5 DOF mostly the same, else a few mm farther (the thin wedge at a corner of
        two joint limits) or nearer (Rust's own 5-DOF search samples ``s`` 64 times and can
        miss a region too).

        Every returned solution is verified: within ``position_limits`` (with ``limits``) and
        its :meth:`tool_position` is the target to rounding (~1e-15 m). With ``limits=False``
        the paper's branch (index 0) and no range checks at a held base.

        Raises :class:`IkError` with ``code`` ``out_of_reach`` (no base tried reaches the
        target), ``joint_limit`` (reached, but not within the joint limits), ``track`` /
        ``rail`` (a held base out of range); ``ValueError`` for a non-finite input or ``z_b``
        on a model without a rail.
        """
        target = tuple(float(v) for v in target)
        if len(target) != 3:
            raise ValueError(f"target has {len(target)} entries, expected 3")
        for v, name in zip(target, ("target.x", "target.y", "target.z")):
            if not math.isfinite(v):
                raise ValueError(f"{name} is not finite")
        if z_b is not None and self.rail is None:
            raise ValueError("z_b: the model has no [rail] (4 DOF)")
        for v, name in ((s, self.joint_names[3]), (z_b, "z_b")):
            if v is not None and not math.isfinite(v):
                raise ValueError(f"{name} is not finite")
        s_range = tuple(self.position_limits[3])
        z_range = self.rail.range if self.rail is not None else (0.0, 0.0)
        if s is not None and (z_b is not None or self.rail is None):
            return self._solve_held(target, float(s), 0.0 if z_b is None else float(z_b),
                                    limits)
        if limits and s is not None and not s_range[0] <= s <= s_range[1]:
            raise self._track_error(s)
        if limits and z_b is not None and not z_range[0] <= z_b <= z_range[1]:
            raise self._rail_error(z_b)
        return self._solve_searched(target, s, z_b, near, limits, s_step, z_step)

    def _track_error(self, s):
        lo, hi = self.position_limits[3]
        return IkError("track", f"{self.joint_names[3]} = {s:.6f} m ({s * 1e3:.1f} mm) is "
                                f"outside the track [{lo:.6f}, {hi:.6f}] m")

    def _rail_error(self, z):
        lo, hi = self.rail.range
        return IkError("rail", f"z_b = {z:.6f} m is outside the rail [{lo:.6f}, {hi:.6f}] m")

    def _solve_held(self, target, s, z, limits):
        if limits:
            lo, hi = self.position_limits[3]
            if not lo <= s <= hi:
                raise self._track_error(s)
            if self.rail is not None and not self.rail.range[0] <= z <= self.rail.range[1]:
                raise self._rail_error(z)
        q, fail = self._solve_at(target, s, z, limits)
        if q is None:
            where = f" at {self.joint_names[3]} = {s:.6f} m" + (
                f", z_b = {z:.6f} m" if self.rail is not None else "")
            self._raise(fail, where)
        return q

    def _track_grid(self, s_grid) -> tuple:
        """``(x, y, cos_phi, sin_phi)`` arrays of the track at ``s_grid`` (cached)."""
        key = (float(s_grid[0]), float(s_grid[-1]), len(s_grid))
        cache = self.__dict__.setdefault("_grid_cache", {})
        if key not in cache:
            pts = [self.track.at(float(v)) for v in s_grid]
            cache[key] = tuple(np.array([p[k] for p in pts]) for k in range(4))
        return cache[key]

    def _default_reference(self, target, s_grid) -> float:
        if self.is_straight:
            lo, hi = self.position_limits[3]
            return float(min(hi, max(lo, target[1])))
        px, py, _, _ = self._track_grid(s_grid)
        d = (px - target[0]) ** 2 + (py - target[1]) ** 2
        return float(s_grid[int(np.argmin(d))])

    def _solve_searched(self, target, s, z_b, near, limits, s_step, z_step):
        rail = self.rail is not None
        s_lo, s_hi = (float(v) for v in self.position_limits[3])
        z_lo, z_hi = self.rail.range if rail else (0.0, 0.0)

        def grid(lo, hi, step):
            return np.linspace(lo, hi, max(2, int(math.ceil((hi - lo) / step)) + 1))

        s_grid = np.array([float(s)]) if s is not None else grid(s_lo, s_hi, s_step)
        z_grid = (np.array([0.0]) if not rail else
                  np.array([float(z_b)]) if z_b is not None else grid(z_lo, z_hi, z_step))
        if near is not None:
            ref = [float(v) for v in np.atleast_1d(np.asarray(near, dtype=float))] + [0.0]
            s_ref, z_ref = ref[0], ref[1] if rail else 0.0
        else:
            s_ref = None
            z_ref = min(z_hi, max(z_lo, 0.0)) if rail else 0.0
        if s is not None:
            s_ref = float(s)
        elif s_ref is None:
            s_ref = self._default_reference(target, s_grid)
        if z_b is not None:
            z_ref = float(z_b)
        # Stay where we are if we can (the reference, clamped into range).
        s0 = min(s_hi, max(s_lo, s_ref))
        z0 = min(z_hi, max(z_lo, z_ref))
        q, fail = self._solve_at(target, s0, z0, limits)
        if q is not None:
            return q
        # The grid, vectorised; then verified candidate by candidate with the exact closed form.
        px, py, cp, sp = self._track_grid(s_grid)
        dx, dy = target[0] - px, target[1] - py
        lx, ly = cp * dx + sp * dy, -sp * dx + cp * dy
        lz = target[2] - (z_grid if rail else np.zeros(1))
        reach, ok = _feasible_grid(self, lx, ly, lz, limits)
        ss, zz = np.meshgrid(s_grid, z_grid)
        found = self._nearest_on_grid(target, ss, zz, ok, (s0, z0), (s_ref, z_ref), limits)
        if found is not None:
            if rail and s is None and z_b is None:
                found = self._refine_2d(target, found, s_grid, z_grid, ok, (s_ref, z_ref),
                                        (s_lo, s_hi), (z0,), limits)
            q, _ = self._solve_at(target, found[0], found[1], limits)
            return q
        what = f"{self.joint_names[3]} in [{s_grid[0]:.6f}, {s_grid[-1]:.6f}] m"
        if rail:
            what += f", z_b in [{z_grid[0]:.6f}, {z_grid[-1]:.6f}] m"
        if not reach.any():
            self._raise(fail, f" (searched {what}; at the reference base)")
        raise IkError("joint_limit",
                      f"no base position gives a solution within the joint limits: searched "
                      f"{what} ({ss.size} grid points); at the reference base: "
                      f"{self._failure_text(fail)}")

    def _nearest_on_grid(self, target, ss, zz, ok, start, ref, limits):
        """The verified feasible grid point nearest ``ref``, moved by bisection along the
        segment towards ``start`` (the infeasible reference clamped into range) to the boundary;
        ``None`` when no grid point is feasible."""
        dist = (ss - ref[0]) ** 2 + (zz - ref[1]) ** 2
        order = np.argsort(np.where(ok, dist, np.inf), axis=None, kind="stable")
        for tries, flat in enumerate(order):
            if not ok.flat[flat] or tries >= 64:
                return None
            good = (float(ss.flat[flat]), float(zz.flat[flat]))
            if not self._ok(target, good[0], good[1], limits):
                continue
            bad = start
            for _ in range(200):
                mid = (0.5 * (good[0] + bad[0]), 0.5 * (good[1] + bad[1]))
                if (math.hypot(good[0] - bad[0], good[1] - bad[1]) <= TRACK_TOLERANCE
                        or mid == good or mid == bad):
                    break
                if self._ok(target, mid[0], mid[1], limits):
                    good = mid
                else:
                    bad = mid
            return good
        return None

    def _nearest_z(self, target, s, z_grid, z_ref, z0, limits):
        """At arc length ``s``: the feasible ``z_b`` nearest ``z_ref`` (the rail's grid, then
        bisection towards ``z0``), or ``None``."""
        if self._ok(target, s, z0, limits):
            return z0
        t = self.track.at(s)
        dx, dy = target[0] - t.x, target[1] - t.y
        lx = np.array([t.cos_phi * dx + t.sin_phi * dy])
        ly = np.array([-t.sin_phi * dx + t.cos_phi * dy])
        # One column: ten times the rail's grid (the corner of two joint limits is a wedge).
        z_fine = np.linspace(z_grid[0], z_grid[-1], 10 * (len(z_grid) - 1) + 1)
        _, ok = _feasible_grid(self, lx, ly, target[2] - z_fine, limits)
        ss = np.full((len(z_fine), 1), s)
        found = self._nearest_on_grid(target, ss, z_fine[:, None], ok, (s, z0), (s, z_ref),
                                      limits)
        return None if found is None else found[1]

    def _refine_2d(self, target, found, s_grid, z_grid, ok, ref, s_range, z0, limits):
        """Both base coordinates searched: from the grid's nearest point, the Rust 5-DOF
        scheme -- for a given ``s`` the nearest feasible ``z_b`` (:meth:`_nearest_z`); the best
        few grid columns, then golden section on ``s`` over the neighbouring grid steps."""
        (s_ref, z_ref), (z0,) = ref, z0

        def score(s, z):
            return (s - s_ref) ** 2 + (z - z_ref) ** 2

        best = (score(*found), found)

        def consider(s):
            z = self._nearest_z(target, s, z_grid, z_ref, z0, limits)
            if z is None:
                return math.inf
            sc = score(s, z)
            nonlocal best
            if sc < best[0]:
                best = (sc, (s, z))
            return sc

        # A column's grid distance overestimates its exact one by at most a z step: refine
        # every column that can still beat the best (nearest first, at most 256).
        col = np.where(ok, (z_grid[:, None] - z_ref) ** 2, np.inf).min(axis=0)
        col = np.sqrt(col + (s_grid - s_ref) ** 2)
        z_step = (z_grid[-1] - z_grid[0]) / max(1, len(z_grid) - 1)
        for j in np.argsort(col, kind="stable")[:256]:
            if not col[j] - z_step <= math.sqrt(best[0]):
                break
            consider(float(s_grid[j]))
        step = (s_grid[-1] - s_grid[0]) / max(1, len(s_grid) - 1)
        a = max(s_range[0], best[1][0] - step)
        b = min(s_range[1], best[1][0] + step)
        r = 0.5 * (math.sqrt(5.0) - 1.0)
        x1, x2 = b - r * (b - a), a + r * (b - a)
        f1, f2 = consider(x1), consider(x2)
        while b - a > 1e-9:
            if f1 <= f2:
                b, x2, f2 = x2, x1, f1
                x1 = b - r * (b - a)
                f1 = consider(x1)
            else:
                a, x1, f1 = x1, x2, f2
                x2 = a + r * (b - a)
                f2 = consider(x2)
        consider(0.5 * (a + b))
        return best[1]

    def _failure_text(self, fail) -> str:
        try:
            self._raise(fail, "")
        except IkError as e:
            return str(e)
        return ""


Model = Arm
"""Another name of :class:`Arm`."""


def _normalize_angle(a: float) -> float:
    """``ik::normalize_angle``: into ``(-pi, pi]``, ``-0.0`` turned into ``0.0``."""
    x = _rem_euclid(a, _TAU)
    if x > math.pi:
        x -= _TAU
    return x + 0.0


def _fit_angle(a: float, r) -> tuple:
    """``ik::limits::fit_angle`` for a finite range: ``(True, value, margin)`` with the
    representative of ``a`` (mod 2 pi) inside ``r`` (snapped onto a bound within
    :data:`ANGLE_TOLERANCE`), or ``(False, nearest value, miss)``."""
    lo, hi = r
    if lo <= a <= hi:
        return True, a, min(a - lo, hi - a)
    v = lo + _rem_euclid(a - lo, _TAU)
    if lo <= v <= hi:
        return True, v, min(v - lo, hi - v)
    above = v - hi
    below = lo - (v - _TAU)
    value, miss, bound = (v, above, hi) if above <= below else (v - _TAU, below, lo)
    if miss <= ANGLE_TOLERANCE:
        return True, bound, 0.0
    return False, value, miss


def _fit_ok(a, lo, hi):
    """Vectorised :func:`_fit_angle`'s verdict."""
    v = lo + np.mod(a - lo, _TAU)
    miss = np.minimum(v - hi, lo - (v - _TAU))
    return ((a >= lo) & (a <= hi)) | (v <= hi) | (miss <= ANGLE_TOLERANCE)


def _feasible_grid(arm: Arm, lx, ly, lz, limits: bool):
    """Reachable and (with ``limits``) in-limit masks, shape ``(len(lz), len(lx))``, of the
    closed form at base-frame targets ``(lx[j], ly[j], lz[i])`` (numpy; a prefilter, every
    candidate is verified by the scalar closed form)."""
    a2, a3 = arm.a2, arm.a3
    w = (np.asarray(lz) - arm.d1)[:, None]
    rho2 = (lx * lx + ly * ly)[None, :]
    d2 = rho2 + w * w
    c3 = (d2 - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
    reach = np.abs(c3) <= 1.0 + REACH_TOLERANCE
    if not limits:
        return reach, reach
    # Only the reachable grid points (most of a long track is out of reach).
    rows, cols = np.nonzero(reach)
    w = w[rows, 0]
    rho2 = rho2[0, cols]
    c3 = np.clip(c3[rows, cols], -1.0, 1.0)
    s3a = np.sqrt(np.maximum(1.0 - c3 * c3, 0.0))
    rho = np.sqrt(rho2)
    lo1, hi1 = arm._arm_limits[0]
    theta1 = np.where(rho2 == 0.0, min(hi1, max(lo1, 0.0)), np.arctan2(ly[cols], lx[cols]))
    k1 = a2 + a3 * c3
    any_ok = np.zeros(rows.shape, dtype=bool)
    (lo2, hi2), (lo3, hi3) = arm._arm_limits[1], arm._arm_limits[2]
    for i in range(4):
        s3 = s3a if i % 2 == 0 else -s3a
        r = -rho if i >= 2 else rho
        k2 = a3 * s3
        t2 = np.arctan2(k1 * w - k2 * r, k1 * r + k2 * w)
        t3 = np.arctan2(s3, c3)
        t1 = theta1 + math.pi if i >= 2 else theta1
        any_ok |= _fit_ok(t1, lo1, hi1) & _fit_ok(t2, lo2, hi2) & _fit_ok(t3, lo3, hi3)
    ok = np.zeros(reach.shape, dtype=bool)
    ok[rows, cols] = any_ok
    return reach, ok


def _validate_model(d1, a2, a3, pos, velocity, effort, bodies, gravity) -> None:
    """``model::validate``, in its order."""
    _positive("geometry.d1", d1)
    _positive("geometry.a2", a2)
    _positive("geometry.a3", a3)
    names = ("limits.theta1", "limits.theta2", "limits.theta3", "limits.track")
    for name, (lo, hi) in zip(names, pos):
        _finite(f"{name}.min", lo)
        _finite(f"{name}.max", hi)
        if lo >= hi:
            raise _empty_range(name, lo, hi)
    for name, (lo, hi) in zip(names[:3], pos[:3]):
        if hi - lo > _TAU + 1e-12:
            raise _invalid(f"{name}.max - min", hi - lo, "<= 2*pi (360 deg)")
    for i in range(4):
        _positive(f"limits.velocity[{i}]", velocity[i])
        _positive(f"limits.effort[{i}]", effort[i])
    for name in _BODY_NAMES:
        if bodies[name] is not None:
            _validate_body(f"bodies.{name}", bodies[name])
    for i, v in enumerate(gravity):
        _finite(f"gravity[{i}]", v)
