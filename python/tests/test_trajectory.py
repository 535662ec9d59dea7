"""wmra.trajectory: Hermite pieces interpolate their knots, are contiguous and C1, and the
peak speeds are the sampled maxima."""

import unittest

import numpy as np

from wmra import trajectory


class Hermite(unittest.TestCase):
    def setUp(self):
        rng = np.random.default_rng(7)
        self.times = 0.123 + np.cumsum(rng.uniform(0.01, 0.2, 12))
        self.q = rng.uniform(-1, 1, (12, 4))
        self.qd = trajectory.finite_difference_velocities(self.times, self.q)
        self.segs = trajectory.hermite(self.times, self.q, self.qd)

    def test_knots_contiguity_and_velocity_continuity(self):
        self.assertEqual(len(self.segs), 11)
        self.assertEqual(self.segs[0].t0, self.times[0])
        for a, b in zip(self.segs, self.segs[1:]):
            self.assertEqual(b.t0, a.t0 + a.duration)  # exact, not to a tolerance
        for k, t in enumerate(self.times):
            np.testing.assert_allclose(trajectory.evaluate(self.segs, t), self.q[k], atol=1e-12)
        for k, s in enumerate(self.segs):
            c = np.array([p.coeffs for p in s.joints])
            h = s.duration
            np.testing.assert_allclose(c[:, 1], self.qd[k], atol=1e-12)
            end_v = c[:, 1] + 2 * c[:, 2] * h + 3 * c[:, 3] * h * h
            np.testing.assert_allclose(end_v, self.qd[k + 1], atol=1e-9)
        np.testing.assert_array_equal(self.qd[0], 0)
        np.testing.assert_array_equal(self.qd[-1], 0)

    def test_peak_speeds_are_the_sampled_maxima(self):
        peak = trajectory.peak_speeds(self.segs)
        sampled = np.zeros(4)
        for s in self.segs:
            x = np.linspace(0, s.duration, 2001)
            for j, p in enumerate(s.joints):
                d = np.polynomial.polynomial.polyder(list(p.coeffs))
                sampled[j] = max(sampled[j], np.abs(np.polynomial.polynomial.polyval(x, d)).max())
        np.testing.assert_allclose(peak, sampled, rtol=1e-5)
        self.assertTrue(np.all(peak >= sampled))

    def test_bad_segments_are_refused(self):
        with self.assertRaises(ValueError):
            trajectory.segment(0.0, 0.0, np.zeros((4, 4)))
        with self.assertRaises(ValueError):
            trajectory.segment(0.0, 1.0, np.zeros((4, 7)))
        with self.assertRaises(ValueError):
            trajectory.segment(0.0, 1.0, np.full((4, 2), np.nan))


if __name__ == "__main__":
    unittest.main()
