"""wmra.arm against the Rust model (`wmra model` JSON lines): FK agrees, FK(IK(p)) = p, the
four branches contain the Rust solution, and both agree on what is reachable within limits."""

import json
import math
import subprocess
import unittest

import numpy as np

from support import wmra_bin
from wmra import arm

TOL = 1e-9


def ask(requests):
    """One `wmra model` process answering every request, in order."""
    exe = wmra_bin("IK/FK cross-check against `wmra model`")
    out = subprocess.run([exe, "model"], input="\n".join(json.dumps(r) for r in requests),
                         capture_output=True, text=True, timeout=120, check=True)
    return [json.loads(line) for line in out.stdout.splitlines()]


def random_q(rng, n):
    lo, hi = arm.POSITION_LIMITS[:, 0], arm.POSITION_LIMITS[:, 1]
    return lo + (hi - lo) * rng.random((n, 4))


def in_limits(q):
    lo, hi = arm.POSITION_LIMITS[:3, 0], arm.POSITION_LIMITS[:3, 1]
    q = np.array([lo[j] + (q[j] - lo[j]) % math.tau for j in range(3)])
    return bool(np.all(q <= hi + 1e-12))


class Arm(unittest.TestCase):
    def test_fk_matches_rust(self):
        qs = random_q(np.random.default_rng(1), 200)
        answers = ask([{"op": "fk", "q": list(q)} for q in qs])
        ours = arm.tool_position(qs)
        theirs = np.array([a["position"] for a in answers])
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-14)

    def test_fk_of_ik_is_the_target_and_rust_picks_one_of_our_branches(self):
        qs = random_q(np.random.default_rng(2), 200)
        targets = arm.tool_position(qs)
        answers = ask([{"op": "ik", "position": list(p), "track": q[3]}
                       for p, q in zip(targets, qs)])
        for q, p, a in zip(qs, targets, answers):
            self.assertIn("q", a, f"Rust IK failed on a pose within limits: {a}")
            ours = arm.branches(p, q[3])
            for b in ours:
                np.testing.assert_allclose(arm.tool_position(b), p, atol=TOL)
            near = arm.solve_near(p, q[3], q + 1e-6)
            np.testing.assert_allclose(near, q, atol=1e-7)
            np.testing.assert_allclose(arm.tool_position(near), p, atol=TOL)
            rust = np.array(a["q"])
            np.testing.assert_allclose(arm.tool_position(rust), p, atol=TOL)
            gap = [max(abs(math.remainder(b[j] - rust[j], math.tau)) for j in range(3))
                   for b in ours]
            self.assertLess(min(gap), 1e-7, f"Rust {rust} is none of our branches {ours}")

    def test_reachability_within_limits_agrees_with_rust(self):
        rng = np.random.default_rng(3)
        targets = np.column_stack([rng.uniform(-0.35, 0.35, 300), rng.uniform(-0.35, 0.35, 300),
                                   rng.uniform(-0.2, 0.45, 300)])
        answers = ask([{"op": "ik", "position": list(p), "track": 0.0} for p in targets])
        both = {"reach": 0, "limit": 0, "ok": 0}
        for p, a in zip(targets, answers):
            try:
                ok = any(in_limits(b) for b in arm.branches(p, 0.0))
                kind = "ok" if ok else "limit"
            except arm.IkError as e:
                self.assertEqual(e.code, "out_of_reach")
                kind = "reach"
            rust = "ok" if "q" in a else ("reach" if "reach" in a["error"] else "limit")
            self.assertEqual(kind, rust, f"target {p}: ours {kind}, Rust {a}")
            both[kind] += 1
        self.assertTrue(all(n > 10 for n in both.values()), both)


if __name__ == "__main__":
    unittest.main()
