"""wmra.arm.Arm on every kind of model file against the real Rust model (`wmra model --model
FILE`, JSON lines; src/model_cmd.rs): the default model, the track round the chair
(examples/models/around-chair.toml, 4 DOF), the track and the vertical rail
(around-chair-rail.toml, 5 DOF) and files with every section.

- info: DOF, joint names, position limits and the track's length are those of `wmra model`.
- FK: 200 seeded random in-limit configurations per model give Rust's position to 1e-12 m
  (the formulas are evaluated in the Rust order with the same libm: in practice bit for bit)
  and its transform to 1e-14.
- IK at a held base: FK(IK(p)) = p to 1e-9 within limits, and `wmra model` with `"track": s`
  (and `"rail": z_b`) solves the same points, with the same branch; on random targets both
  agree on ok / out of reach / joint limit.
- IK with the base searched: within limits, FK(IK(p)) = p, Rust solves at the base we chose,
  and the base is as near the reference as Rust's `"policy": "nearest"` (at 4 DOF, where Rust's
  search is exact, never nearer and in 95% the same to 1e-9 m; at 5 DOF within 5 mm, 75% the
  same).
- Bad files are refused naming the field, by the Python loader and by `wmra model`.

The binary: $WMRA_BIN (tests/python_planner.rs sets it to the `wmra` it built), else
$CARGO_TARGET_DIR/debug/wmra, else /root/.cache/wmra-target/debug/wmra. Without one the tests
FAIL (a skipped cross-check would be a defect) saying to set WMRA_BIN.
"""

import json
import math
import os
import subprocess
import tempfile
import unittest
from pathlib import Path

import numpy as np

from wmra import arm

REPO = Path(__file__).resolve().parents[2]
FALLBACK_BIN = Path("/root/.cache/wmra-target/debug/wmra")
MODELS = {
    "default": None,
    "around-chair": REPO / "examples" / "models" / "around-chair.toml",
    "around-chair-rail": REPO / "examples" / "models" / "around-chair-rail.toml",
}
FK_TOL = 1e-12
IK_TOL = 1e-9

# Every section, a clockwise arc, a track not through the origin, a rail with its own speed,
# effort and slider, limits in degrees, a payload and another gravity.
FULL = """
gravity = [0.5, 0.0, -9.7]
[geometry]
d1 = 0.12
a2 = 0.2
a3 = 0.18
[limits]
theta1_deg = [-30.0, 200.0]
theta2_deg = [-10.0, 95.0]
theta3_deg = [5.0, 150.0]
track_m = [0.05, 0.7]
velocity = [2.0, 2.5, 3.0, 0.4]
effort = [6.0, 12.0, 6.0, 60.0]
[bodies.payload]
mass = 0.2
com = [0.0, 0.0, 0.0]
inertia = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
[bodies.carriage]
mass = 0.6
com = [0.0, 0.0, -0.02]
inertia = [4e-4, 5e-4, 6e-4, 0.0, 0.0, 0.0]
[[track.segment]]
kind = "line"
from = [0.1, -0.2]
to = [0.4, 0.2]
[[track.segment]]
kind = "arc"
center = [0.56, 0.08]
radius = 0.2
from_deg = 143.13010235415598
sweep_deg = -60.0
[rail]
z_m = [-0.2, 0.25]
velocity = 0.25
effort = 70
[rail.slider]
mass = 0.4
com = [0.0, 0.0, -0.03]
inertia = [3e-4, 3e-4, 4e-4, 0.0, 0.0, 0.0]
"""
# One line from the origin along +y0 and no rail: the straight track (joint y_b), but with a
# finite length; with a rail the general formulas run on the same line.
STRAIGHT_LINE = """
[[track.segment]]
kind = "line"
from = [0.0, 0.0]
to = [0.0, 0.6]
"""
STRAIGHT_RAIL = STRAIGHT_LINE + "[rail]\nz_m = [-0.1, 0.2]\n"


def wmra_bin() -> str:
    env = os.environ.get("WMRA_BIN")
    if env:
        if Path(env).is_file():
            return env
        raise AssertionError(f"WMRA_BIN={env} is not a file: set WMRA_BIN to the built `wmra`")
    candidates = []
    if os.environ.get("CARGO_TARGET_DIR"):
        candidates.append(Path(os.environ["CARGO_TARGET_DIR"]) / "debug" / "wmra")
    candidates.append(FALLBACK_BIN)
    for c in candidates:
        if c.is_file():
            return str(c)
    raise AssertionError(
        "the cross-check against `wmra model` needs the Rust binary: set WMRA_BIN to the built "
        f"`wmra` (tests/python_planner.rs does), or build it to {FALLBACK_BIN} "
        "(CARGO_TARGET_DIR=/root/.cache/wmra-target cargo build -p wmra); none of "
        f"{[str(c) for c in candidates]} exists")


def model_args(path):
    return [] if path is None else ["--model", str(path)]


def ask(path, requests):
    """One `wmra model` process answering every request, in order."""
    out = subprocess.run([wmra_bin(), "model", *model_args(path)],
                         input="".join(json.dumps(r) + "\n" for r in requests),
                         capture_output=True, text=True, timeout=300)
    if out.returncode != 0:
        raise AssertionError(f"wmra model {model_args(path)} failed: {out.stderr}")
    answers = [json.loads(line) for line in out.stdout.splitlines()]
    if len(answers) != len(requests):
        raise AssertionError(f"{len(requests)} requests, {len(answers)} answers")
    return answers


class Files:
    """Temporary model files for the texts above."""

    def __init__(self):
        self.dir = tempfile.TemporaryDirectory()

    def write(self, name, text):
        p = Path(self.dir.name) / name
        p.write_text(text)
        return p


def all_models(files):
    out = dict(MODELS)
    out["full"] = files.write("full.toml", FULL)
    out["straight-line"] = files.write("straight-line.toml", STRAIGHT_LINE)
    out["straight-rail"] = files.write("straight-rail.toml", STRAIGHT_RAIL)
    return out


def random_q(model, rng, n, widen=0.0):
    lim = model.position_limits
    lo, hi = lim[:, 0], lim[:, 1]
    span = hi - lo
    return lo - widen * span + (1 + 2 * widen) * span * rng.random((n, model.dof))


def in_limits(model, q):
    lim = model.position_limits
    return bool(np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1]))


def kind_of_rust(answer):
    if "q" in answer:
        return "ok"
    e = answer["error"]
    if "reachable annulus" in e:
        return "out_of_reach"
    if "outside its limits" in e:
        return "joint_limit"
    return e


class ModelFiles(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.files = Files()
        cls.paths = all_models(cls.files)
        cls.models = {k: arm.Arm.load(p) for k, p in cls.paths.items()}

    @classmethod
    def tearDownClass(cls):
        cls.files.dir.cleanup()

    def test_the_default_model_is_the_module_constants(self):
        m = arm.Arm.load()
        self.assertEqual((m.d1, m.a2, m.a3), (arm.D1, arm.A2, arm.A3))
        self.assertEqual(m.joint_names, arm.JOINT_NAMES)
        np.testing.assert_array_equal(m.position_limits, arm.POSITION_LIMITS)
        np.testing.assert_array_equal(m.velocity_limits, arm.VELOCITY_LIMITS)
        self.assertTrue(m.is_straight)
        self.assertEqual(m.track.length, math.inf)

    def test_info_agrees_with_rust(self):
        expect_names = {"default": arm.JOINT_NAMES, "straight-line": arm.JOINT_NAMES,
                        "around-chair": ("theta1", "theta2", "theta3", "s"),
                        "around-chair-rail": arm.CHAIN_JOINT_NAMES,
                        "full": arm.CHAIN_JOINT_NAMES, "straight-rail": arm.CHAIN_JOINT_NAMES}
        for name, path in self.paths.items():
            with self.subTest(model=name):
                m = self.models[name]
                (info,) = ask(path, [{"op": "info"}])
                self.assertEqual(info["dof"], m.dof)
                self.assertEqual(tuple(info["joint_names"]), m.joint_names)
                self.assertEqual(m.joint_names, expect_names[name])
                # Exact: both compute degrees * (pi / 180) and the track's length the same way.
                self.assertEqual(info["position_limits"], m.position_limits.tolist())
                length = info["track_length"]  # JSON has no inf: serde_json writes null
                self.assertEqual(math.inf if length is None else length, m.track.length)

    def test_fk_agrees_with_rust(self):
        for name, path in self.paths.items():
            with self.subTest(model=name):
                m = self.models[name]
                rng = np.random.default_rng(10 + len(name))
                # 200 in limits, then 50 beyond them (angles wrap, s past the track's ends).
                qs = np.vstack([random_q(m, rng, 200), random_q(m, rng, 50, widen=0.3)])
                answers = ask(path, [{"op": "fk", "q": q.tolist()} for q in qs])
                for a in answers:
                    self.assertIn("position", a, a)
                theirs = np.array([a["position"] for a in answers])
                ours = m.tool_position(qs)
                np.testing.assert_allclose(ours, theirs, rtol=0, atol=FK_TOL,
                                           err_msg=f"FK of {name}")
                exact = int(np.sum(np.all(ours == theirs, axis=1)))
                self.assertGreaterEqual(exact, len(qs) * 9 // 10,
                                        f"{name}: only {exact}/{len(qs)} FK bit for bit")
                tf = np.array([m.tool_transform(q) for q in qs])
                np.testing.assert_allclose(tf, np.array([a["transform"] for a in answers]),
                                           rtol=0, atol=1e-14, err_msg=f"transform of {name}")

    def test_ik_at_a_held_base_roundtrips_and_rust_agrees(self):
        for name, path in self.paths.items():
            with self.subTest(model=name):
                m = self.models[name]
                qs = random_q(m, np.random.default_rng(20 + len(name)), 200)
                targets = m.tool_position(qs)
                reqs = []
                for p, q in zip(targets, qs):
                    r = {"op": "ik", "position": p.tolist(), "track": float(q[3])}
                    if m.rail is not None:
                        r["rail"] = float(q[4])
                    reqs.append(r)
                answers = ask(path, reqs)
                same = 0
                for p, q, a in zip(targets, qs, answers):
                    z = float(q[4]) if m.rail is not None else None
                    ours = m.solve(p, s=float(q[3]), z_b=z)
                    self.assertTrue(in_limits(m, ours), f"{name}: {ours} outside the limits")
                    np.testing.assert_allclose(m.tool_position(ours), p, rtol=0, atol=IK_TOL)
                    self.assertEqual(ours[3], q[3])
                    self.assertIn("q", a, f"{name}: Rust IK failed on a pose within limits: {a}")
                    rust = np.array(a["q"])
                    np.testing.assert_allclose(m.tool_position(rust), p, rtol=0, atol=IK_TOL)
                    # The same branch (the largest margin): the same angles to rounding.
                    np.testing.assert_allclose(ours, rust, rtol=0, atol=1e-9,
                                               err_msg=f"{name}: target {p}")
                    same += bool(np.all(ours == rust))
                    # Our four branches hold the solution.
                    gap = [max(abs(math.remainder(b[j] - ours[j], math.tau)) for j in range(3))
                           for b in m.branches(p, float(q[3]), 0.0 if z is None else z)]
                    self.assertLess(min(gap), 1e-12)
                self.assertGreaterEqual(same, 190, f"{name}: {same}/200 IK bit for bit")

    def test_reachability_at_a_held_base_agrees_with_rust(self):
        for name, path in self.paths.items():
            with self.subTest(model=name):
                m = self.models[name]
                rng = np.random.default_rng(30 + len(name))
                n = 300
                s = rng.uniform(*m.position_limits[3], n)
                z = (rng.uniform(*m.rail.range, n) if m.rail is not None else np.zeros(n))
                reach = m.a2 + m.a3
                local = np.column_stack([rng.uniform(-1.1, 1.1, n) * reach,
                                         rng.uniform(-1.1, 1.1, n) * reach,
                                         m.d1 + rng.uniform(-1.1, 1.1, n) * reach])
                targets = np.array([(m.base_transform(si, zi) @ np.append(p, 1.0))[:3]
                                    for si, zi, p in zip(s, z, local)])
                reqs = []
                for p, si, zi in zip(targets, s, z):
                    r = {"op": "ik", "position": p.tolist(), "track": float(si)}
                    if m.rail is not None:
                        r["rail"] = float(zi)
                    reqs.append(r)
                answers = ask(path, reqs)
                count = {"ok": 0, "out_of_reach": 0, "joint_limit": 0}
                for p, si, zi, a in zip(targets, s, z, answers):
                    try:
                        q = m.solve(p, s=float(si), z_b=float(zi) if m.rail is not None else None)
                        np.testing.assert_allclose(m.tool_position(q), p, rtol=0, atol=IK_TOL)
                        self.assertTrue(in_limits(m, q))
                        kind = "ok"
                    except arm.IkError as e:
                        kind = e.code
                    self.assertEqual(kind, kind_of_rust(a), f"{name}: target {p}: ours {kind}, "
                                                            f"Rust {a}")
                    count[kind] += 1
                self.assertTrue(all(v >= 10 for v in count.values()), f"{name}: {count}")

    def test_ik_with_the_base_searched(self):
        for name, path in self.paths.items():
            with self.subTest(model=name):
                m = self.models[name]
                rng = np.random.default_rng(40 + len(name))
                # Configurations well inside the limits: their feasible bases are wide.
                lim = m.position_limits
                lo, hi = lim[:, 0], lim[:, 1]
                mid, half = 0.5 * (lo + hi), 0.4 * (hi - lo)
                n = 40 if m.rail is not None else 100
                qs = mid - half + 2 * half * rng.random((n, m.dof))
                targets = m.tool_position(qs)
                refs = [(float(rng.uniform(lo[3], hi[3])),
                         float(rng.uniform(lo[4], hi[4])) if m.rail is not None else 0.0)
                        for _ in range(n)]
                reqs = []
                for p, (s, z) in zip(targets, refs):
                    r = {"op": "ik", "position": p.tolist(), "policy": "nearest", "track": s}
                    if m.rail is not None:
                        r["rail"] = z
                    reqs.append(r)
                answers = ask(path, reqs)
                ours_all = [m.solve(p, near=ref) for p, ref in zip(targets, refs)]
                # Rust agrees that the base we chose reaches the target within limits.
                held = []
                for p, q in zip(targets, ours_all):
                    r = {"op": "ik", "position": p.tolist(), "track": float(q[3])}
                    if m.rail is not None:
                        r["rail"] = float(q[4])
                    held.append(r)
                for q, a in zip(ours_all, ask(path, held)):
                    self.assertIn("q", a, f"{name}: Rust refuses our base {q}: {a}")
                same = 0
                for p, ref, a, ours in zip(targets, refs, answers, ours_all):
                    self.assertTrue(in_limits(m, ours), f"{name}: {ours} outside the limits")
                    np.testing.assert_allclose(m.tool_position(ours), p, rtol=0, atol=IK_TOL)
                    self.assertIn("q", a, f"{name}: Rust found no base for {p}: {a}")
                    rust = np.array(a["q"])
                    np.testing.assert_allclose(m.tool_position(rust), p, rtol=0, atol=IK_TOL)

                    def dist(q, ref=ref):
                        dz = q[4] - ref[1] if m.rail is not None else 0.0
                        return math.hypot(q[3] - ref[0], dz)

                    if m.rail is None:
                        # Rust's 4-DOF nearest is exact: ours cannot be nearer, and our
                        # bisection ends on the same interval end.
                        self.assertGreaterEqual(dist(ours), dist(rust) - 1e-9, f"{name}: {p}")
                    else:
                        # Both search on grids (ours 1 mm x 5 mm, Rust's 64 samples of s).
                        self.assertLessEqual(dist(ours), dist(rust) + 5e-3, f"{name}: {p}")
                    same += abs(dist(ours) - dist(rust)) <= 1e-9
                least = n * 19 // 20 if m.rail is None else n * 3 // 4
                self.assertGreaterEqual(same, least,
                                        f"{name}: as near as Rust in only {same}/{n}")
                # And the default reference.
                for p in targets[:10]:
                    q = m.solve(p)
                    self.assertTrue(in_limits(m, q))
                    np.testing.assert_allclose(m.tool_position(q), p, rtol=0, atol=IK_TOL)

    def test_ik_errors(self):
        m = self.models["around-chair-rail"]
        with self.assertRaises(arm.IkError) as e:
            m.solve([5.0, 0.0, 0.0], s=0.3, z_b=0.0)
        self.assertEqual(e.exception.code, "out_of_reach")
        with self.assertRaises(arm.IkError) as e:
            m.solve([0.2, 0.1, 0.1], s=2.0, z_b=0.0)
        self.assertEqual(e.exception.code, "track")
        with self.assertRaises(arm.IkError) as e:
            m.solve([0.2, 0.1, 0.1], s=0.2, z_b=1.0)
        self.assertEqual(e.exception.code, "rail")
        with self.assertRaises(arm.IkError) as e:
            m.solve([5.0, 0.0, 0.0])
        self.assertEqual(e.exception.code, "out_of_reach")
        with self.assertRaises(ValueError):
            self.models["around-chair"].solve([0.2, 0.1, 0.1], s=0.2, z_b=0.0)
        with self.assertRaises(ValueError):
            m.tool_position([0.0, 0.0, 0.0, 0.0])


# (file text, the field the error must name, what Rust's message must contain).
BAD = [
    ("[geometry]\nd1 = 0.1\na2 = -0.15\na3 = 0.16\n", "geometry.a2", "geometry.a2"),
    ("[geometry]\nd1 = 0.1\na2 = 0.15\na3 = 0.16\nd4 = 1.0\n", "geometry.d4", "d4"),
    ("[geometry]\nd1 = 0.1\na2 = 0.15\n", "geometry.a3", "a3"),
    ("[geometry]\nd1 = true\na2 = 0.15\na3 = 0.16\n", "geometry.d1", "geometry.d1"),
    ("[limits]\ntrack_m = [0.0, 0.1, 0.2]\n", "limits.track_m", "limits.track_m"),
    ("colour = 1\n", "colour", "colour"),
    ("[limits]\ntheta1 = [0.0, 180.0]\n", "limits.theta1", "theta1"),
    ("[limits]\ntheta2_deg = [90.0, 0.0]\n", "limits.theta2", "limits.theta2"),
    ("[limits]\ntheta1_deg = [-200.0, 200.0]\n", "limits.theta1.max - min", "limits.theta1"),
    ("[limits]\nvelocity = [1.0, 1.0, -1.0, 1.0]\n", "limits.velocity[2]", "limits.velocity[2]"),
    ("[limits]\neffort = [1.0, 0.0, 1.0, 1.0]\n", "limits.effort[1]", "limits.effort[1]"),
    ("[limits]\ntrack_m = [0.0, inf]\n", "limits.track.max", "limits.track.max"),
    ("[bodies.forearm]\nmass = -0.1\ncom = [0.08, 0.0, 0.0]\n"
     "inertia = [1e-5, 2e-4, 2e-4, 0.0, 0.0, 0.0]\n", "bodies.forearm.mass",
     "bodies.forearm.mass"),
    ("[bodies.upper_arm]\nmass = 0.1\ncom = [0.0, 0.0, 0.0]\n"
     "inertia = [1.0, 0.1, 0.1, 0.0, 0.0, 0.0]\n", "bodies.upper_arm.inertia (principal moment",
     "triangle inequality"),
    ("[bodies.wheel]\nmass = 0.1\ncom = [0.0, 0.0, 0.0]\n"
     "inertia = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n", "bodies.wheel", "wheel"),
    ("gravity = [0.0, nan, -9.81]\n", "gravity[1]", "gravity[1]"),
    ("[[track.segment]]\nkind = \"arc\"\ncenter = [0.0, 0.0]\nradius = -0.1\nfrom_deg = 0.0\n"
     "sweep_deg = 90.0\n", "track.segment[0].radius", "track.segment[0].radius"),
    ("[[track.segment]]\nkind = \"arc\"\ncenter = [0.0, 0.0]\nradius = 0.1\nfrom_deg = 0.0\n"
     "sweep_deg = 400.0\n", "track.segment[0].sweep_deg", "track.segment[0].sweep_deg"),
    ("[[track.segment]]\nkind = \"line\"\nfrom = [0.0, 0.0]\nto = [0.0, 0.0]\n",
     "track.segment[0].to (length)", "track.segment[0].to (length)"),
    ("[[track.segment]]\nkind = \"arc\"\ncentre = [0.0, 0.0]\nradius = 1.0\nfrom_deg = 0.0\n"
     "sweep_deg = 1.0\n", "track.segment[0].centre", "centre"),
    ("[[track.segment]]\nkind = \"spline\"\n", "track.segment[0].kind", "spline"),
    ("[track]\nsegment = []\n", "track.segment (count)", "track.segment"),
    ("[[track.segment]]\nkind = \"line\"\nfrom = [0.0, 0.0]\nto = [0.0, 0.5]\n"
     "[[track.segment]]\nkind = \"line\"\nfrom = [0.0, 0.5]\nto = [-0.3, 0.5]\n",
     "track.segment[1] start heading", "track.segment[1] start heading"),
    ("[[track.segment]]\nkind = \"line\"\nfrom = [0.0, 0.0]\nto = [0.0, 0.5]\n"
     "[[track.segment]]\nkind = \"line\"\nfrom = [0.0, 0.505]\nto = [0.0, 0.8]\n",
     "track.segment[1] start", "track.segment[1] start"),
    ("[limits]\ntrack_m = [0.0, 2.0]\n[[track.segment]]\nkind = \"line\"\nfrom = [0.0, 0.0]\n"
     "to = [0.0, 1.0]\n", "limits.track_m[1]", "limits.track_m[1]"),
    ("[limits]\ntrack_m = [-0.1, 0.5]\n[[track.segment]]\nkind = \"line\"\nfrom = [0.0, 0.0]\n"
     "to = [0.0, 1.0]\n", "limits.track_m[0]", "limits.track_m[0]"),
    ("[rail]\nz_m = [0.3, -0.4]\n", "rail.z_m", "rail.z_m"),
    ("[rail]\nz_m = [0.0, 0.3]\nvelocity = -1.0\n", "rail.velocity", "rail.velocity"),
    ("[rail]\nz_m = [0.0, 0.3]\neffort = 0\n", "rail.effort", "rail.effort"),
    ("[rail]\nz_m = [0.0, 0.3]\nspeed = 1.0\n", "rail.speed", "speed"),
    ("[rail]\nvelocity = 1.0\n", "rail.z_m", "z_m"),
    ("[rail]\nz_m = [0.0, 0.3]\n[rail.slider]\nmass = 0.0\ncom = [0.0, 0.0, 0.0]\n"
     "inertia = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n", "rail.slider.mass", "rail.slider.mass"),
]


class BadFiles(unittest.TestCase):
    def test_bad_files_are_refused_naming_the_field(self):
        with tempfile.TemporaryDirectory() as d:
            for i, (text, field, rust_needle) in enumerate(BAD):
                with self.subTest(field=field):
                    with self.assertRaises(arm.ModelError) as e:
                        arm.Arm.from_toml_str(text)
                    self.assertIsInstance(e.exception, ValueError)
                    self.assertIn(field, str(e.exception))
                    self.assertTrue(str(e.exception.field).startswith(field.split(" ")[0]),
                                    (e.exception.field, field))
                    p = Path(d) / f"bad{i}.toml"
                    p.write_text(text)
                    out = subprocess.run([wmra_bin(), "model", "--model", str(p)],
                                         input='{"op":"info"}\n', capture_output=True,
                                         text=True, timeout=60)
                    self.assertNotEqual(out.returncode, 0, f"Rust accepted {text!r}: "
                                                           f"{out.stdout}")
                    self.assertIn(rust_needle, out.stderr)

    def test_the_python_loader_reads_integers_and_keeps_defaults(self):
        m = arm.Arm.from_toml_str("[geometry]\nd1 = 1\na2 = 2\na3 = 3\n[limits]\n"
                                  "theta2_deg = [0, 45]\n")
        self.assertEqual((m.d1, m.a2, m.a3), (1.0, 2.0, 3.0))
        self.assertEqual(m.position_limits[1, 1], 45 * (math.pi / 180.0))
        self.assertEqual(m.position_limits[0, 1], arm.POSITION_LIMITS[0, 1])
        with self.assertRaises(arm.ModelError):
            arm.Arm.from_toml_str("not toml = = 1")


if __name__ == "__main__":
    unittest.main()
