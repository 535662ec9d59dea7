"""examples/python/straight_line.py's plan: on the line, at rest at both ends, within the
velocity limits, and rejections that name the sample."""

import importlib.util
import math
import unittest

import numpy as np

from support import REPO
from wmra import Reject, arm, trajectory
from wmra.planner import Admission
from wmra.v1 import wmra_pb2 as pb

HOME = np.array([math.pi / 2, math.pi / 4, math.pi / 2, 0.0])
GOAL = (0.10, -0.05, 0.25)  # the goal of tests/python_planner.rs

spec = importlib.util.spec_from_file_location("straight_line",
                                              REPO / "examples" / "python" / "straight_line.py")
line = importlib.util.module_from_spec(spec)
spec.loader.exec_module(line)


def admission(target, duration=None, t=0.25, q=HOME):
    g = pb.Goal(id=1, target=pb.Vec3(x=target[0], y=target[1], z=target[2]), planner="line")
    if duration is not None:
        g.duration = duration
    return Admission(1, 250, t, q, np.zeros(4), g, pb.Admission())


def distance_from_line(p, a, b):
    d = (b - a) / np.linalg.norm(b - a)
    v = p - a
    return np.linalg.norm(v - np.outer(v @ d, d), axis=1)


class StraightLine(unittest.TestCase):
    def test_the_reference_follows_the_line_within_the_limits(self):
        tr, info = line.plan_line(admission(GOAL), 64)
        self.assertEqual(info.timing, "velocity_limits")
        segs = tr.segments
        self.assertEqual(len(segs), 64)
        self.assertEqual(segs[0].t0, 0.25)
        end = segs[-1].t0 + segs[-1].duration
        ts = np.linspace(0.25, end, 5001)
        q = np.array([trajectory.evaluate(segs, t) for t in ts])
        p = arm.tool_position(q)
        start = arm.tool_position(HOME)
        self.assertLess(distance_from_line(p, start, np.array(GOAL)).max(), 1e-5)
        np.testing.assert_allclose(arm.tool_position(tr.target_q), GOAL, atol=1e-12)
        np.testing.assert_array_equal(q[:, 3], 0.0)  # the track stays put
        peak = trajectory.peak_speeds(segs)
        ratio = peak / arm.VELOCITY_LIMITS
        self.assertTrue(np.all(ratio <= line.SPEED_FRACTION * (1 + 1e-9)), ratio)
        self.assertAlmostEqual(ratio.max(), line.SPEED_FRACTION)  # the shortest such duration
        np.testing.assert_array_equal([p.coeffs[1] for p in segs[0].joints], 0)  # from rest

    def test_a_given_duration_is_kept_or_refused_when_too_fast(self):
        tr, info = line.plan_line(admission(GOAL, duration=3.0), 16)
        segs = tr.segments
        self.assertEqual(info.timing, "goal")
        self.assertAlmostEqual(segs[-1].t0 + segs[-1].duration, 0.25 + 3.0, places=12)
        with self.assertRaises(Reject) as e:
            line.plan_line(admission(GOAL, duration=0.1), 16)
        self.assertEqual(e.exception.code, "speed_limit")
        self.assertIn("needs >=", e.exception.reason)

    def test_rejections_name_the_sample(self):
        with self.assertRaises(Reject) as e:
            line.plan_line(admission((0.2, -0.02, 0.2)), 64)
        self.assertEqual(e.exception.code, "joint_limit")
        self.assertIn("Goal.target: line sample 43/64 at (0.1596, -0.0174, 0.2241) m: theta2",
                      e.exception.reason)
        # Within the limits a line meets a joint limit before the edge of the reach; from a
        # straight arm (theta3 = 0, outside its limit) further out is out of reach at once.
        straight = np.array([math.pi / 2, 0.3, 0.0, 0.0])
        with self.assertRaises(Reject) as e:
            line.plan_line(admission((0.0, 0.4, 0.3), q=straight), 8)
        self.assertEqual(e.exception.code, "out_of_reach")
        self.assertIn("line sample 1/8", e.exception.reason)
        with self.assertRaises(Reject) as e:
            line.plan_line(pb_via(admission(GOAL)), 8)
        self.assertEqual(e.exception.code, "unsupported")


def pb_via(adm):
    adm.goal.via.add(x=0.1, y=0.0, z=0.2)
    return adm

if __name__ == "__main__":
    unittest.main()
