"""wmra.planner.Book, the contract without Zenoh: headers, epochs, steps, repeats, rejections."""

import logging
import unittest

import numpy as np

from wmra import Reject, planner, trajectory
from wmra.v1 import wmra_pb2 as pb


def admission(epoch=7, step=10, goal_id=5, name="line", schema=2):
    return pb.Admission(
        header=pb.Header(schema=schema, source="plant/main", epoch=epoch), step=step,
        t=step * 1e-3, q=[1.0, 0.6, 1.2, 0.2], qd=[0.0] * 4,
        goal=pb.Goal(id=goal_id, target=pb.Vec3(x=0.1, y=0.2, z=0.3), planner=name),
    ).SerializeToString()


def straight(adm):
    q = np.array([adm.q, adm.q + 0.1])
    segs = trajectory.hermite([adm.t, adm.t + 1.0], q, np.zeros((2, 4)))
    return trajectory.trajectory(segs, q[-1])


class Book(unittest.TestCase):
    def setUp(self):
        logging.disable(logging.CRITICAL)
        self.addCleanup(logging.disable, logging.NOTSET)
        self.calls = []

        def plan(adm):
            self.calls.append(adm)
            return straight(adm)

        self.book = planner.Book("line", plan)

    def test_a_result_carries_header_epoch_goal_and_step(self):
        out = self.book.on_admission(admission())
        self.assertEqual(len(out), 1)
        r = out[0]
        self.assertEqual((r.header.schema, r.header.source, r.header.epoch), (2, "planner/line", 7))
        self.assertEqual((r.goal_id, r.step), (5, 10))
        self.assertEqual(r.trajectory.segments[0].t0, 10e-3)
        adm = self.calls[0]
        self.assertEqual((adm.epoch, adm.step, adm.goal_id, adm.duration), (7, 10, 5, None))
        np.testing.assert_array_equal(adm.target, [0.1, 0.2, 0.3])

    def test_a_repeat_gets_the_same_bytes_without_planning_again(self):
        first = self.book.on_admission(admission())[0].SerializeToString()
        again = self.book.on_admission(admission())
        self.assertEqual([m.SerializeToString() for m in again], [first])
        self.assertEqual(len(self.calls), 1)
        out = self.book.on_admission(admission(step=11))
        self.assertEqual(out[0].code, "readmitted_goal")
        self.assertEqual(len(self.book.history()), 1)

    def test_a_new_epoch_is_a_new_run_and_old_ones_are_dropped(self):
        self.book.on_admission(admission(epoch=1))
        r = self.book.on_admission(admission(epoch=2))[0]
        self.assertEqual(r.header.epoch, 2)
        self.assertEqual(len(self.calls), 2)
        for e in range(3, 3 + planner.KEPT_EPOCHS):
            self.book.on_admission(admission(epoch=e))
        h = self.book.history()
        self.assertEqual(len(h), planner.KEPT_EPOCHS)
        self.assertEqual(h[0].header.epoch, 3)

    def test_an_earlier_run_or_a_sender_that_is_no_plant_is_ignored(self):
        self.book.on_admission(admission(epoch=5))
        out = self.book.on_admission(admission(epoch=4))
        self.assertEqual([m.code for m in out], ["stale_admission"])
        self.assertIn("epoch 4, an earlier run's than epoch 5", out[0].message)
        forged = pb.Admission.FromString(admission(epoch=6))
        forged.header.source = "cli/storm"
        out = self.book.on_admission(forged.SerializeToString())
        self.assertEqual([m.code for m in out], ["foreign_source"])
        self.assertEqual(len(self.calls), 1)

    def test_rejections_and_errors_are_results_and_events(self):
        def reject(adm):
            raise Reject("joint_limit", "theta2")

        book = planner.Book("line", reject)
        r, ev = book.on_admission(admission())
        self.assertEqual((r.rejected.code, r.rejected.reason), ("joint_limit", "theta2"))
        self.assertEqual((ev.code, ev.severity, ev.goal_id, ev.step),
                         ("joint_limit", pb.SEVERITY_ERROR, 5, 10))
        book = planner.Book("line", lambda adm: 1 / 0)
        r, _ = book.on_admission(admission())
        self.assertEqual(r.rejected.code, "planner_error")
        self.assertIn("ZeroDivisionError", r.rejected.reason)
        book = planner.Book("line", lambda adm: pb.Rejection(code="x" * 99, reason="y" * 5000))
        r, _ = book.on_admission(admission())
        self.assertEqual((len(r.rejected.code), len(r.rejected.reason)), (64, 4096))

    def test_a_plan_may_say_how_it_was_timed(self):
        book = planner.Book("line", lambda adm: (straight(adm), pb.PlanInfo(timing="goal")))
        r = book.on_admission(admission())[0]
        self.assertEqual(r.info.timing, "goal")
        self.assertTrue(r.HasField("trajectory"))

    def test_other_planners_bad_schema_and_garbage(self):
        self.assertEqual(self.book.on_admission(admission(name="default")), [])
        self.assertEqual(self.book.on_admission(admission(schema=1))[0].code, "schema_mismatch")
        self.assertEqual(self.book.on_admission(b"\xff\xff\xff")[0].code, "decode_error")
        self.assertEqual(self.book.on_admission(admission(goal_id=0))[0].code, "invalid_admission")
        self.assertEqual(self.calls, [])


if __name__ == "__main__":
    unittest.main()
