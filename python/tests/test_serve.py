"""wmra.planner.serve over loopback Zenoh (multicast scouting off): the token, an answered
Admission, the identical answer to a repeat, the history queryable, and a clean stop."""

import logging
import socket
import threading
import time
import unittest

from support import require
from test_planner import admission, straight

from wmra import planner
from wmra.v1 import wmra_pb2 as pb

TIMEOUT = 10.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def alive(session, key) -> bool:
    return any(r.ok is not None for r in session.liveliness().get(key, timeout=1.0))


def wait_for(what, condition):
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError(f"no {what} within {TIMEOUT} s")


class Serve(unittest.TestCase):
    def test_the_planner_on_the_bus(self):
        zenoh = require("zenoh", "the planner helper over Zenoh", "pip install ./python")
        logging.disable(logging.INFO)
        self.addCleanup(logging.disable, logging.NOTSET)
        port, run = free_port(), "pytest-serve"
        stop = threading.Event()
        kwargs = dict(listen=[f"tcp/127.0.0.1:{port}"], multicast_scouting=False,
                      info=pb.PlannerInfo(description="test"), stop=stop)
        th = threading.Thread(target=planner.serve, args=(run, "line", straight), kwargs=kwargs,
                              daemon=True)
        th.start()
        self.addCleanup(th.join, TIMEOUT)
        self.addCleanup(stop.set)
        plant = zenoh.open(planner.zenoh_config(connect=[f"tcp/127.0.0.1:{port}"],
                                                multicast_scouting=False))
        self.addCleanup(plant.close)
        plans = []
        sub = plant.declare_subscriber(f"wmra/{run}/plan/line",
                                       lambda s: plans.append(s.payload.to_bytes()))
        self.addCleanup(sub.undeclare)
        token = f"wmra/{run}/alive/planner/line"
        wait_for(f"token {token}", lambda: alive(plant, token))
        pub = plant.declare_publisher(f"wmra/{run}/admission/line")
        pub.put(admission(epoch=3, step=0, goal_id=1))
        wait_for("PlanResult", lambda: len(plans) == 1)
        pub.put(admission(epoch=3, step=0, goal_id=1))  # the plant re-sent the state
        wait_for("repeated PlanResult", lambda: len(plans) == 2)
        self.assertEqual(plans[0], plans[1])
        r = pb.PlanResult.FromString(plans[0])
        self.assertEqual((r.header.epoch, r.goal_id, r.step), (3, 1, 0))
        history = [x.ok.payload.to_bytes()
                   for x in plant.get(f"wmra/{run}/plan/history/*", timeout=5.0)
                   if x.ok is not None]
        self.assertEqual(history, [plans[0]])
        infos = [pb.PlannerInfo.FromString(x.ok.payload.to_bytes())
                 for x in plant.get(f"wmra/{run}/planners/*", timeout=5.0) if x.ok is not None]
        self.assertEqual([(i.name, i.description, i.header.source, i.header.schema) for i in infos],
                         [("line", "test", "planner/line", 2)])
        stop.set()
        th.join(TIMEOUT)
        self.assertFalse(th.is_alive(), "serve did not return after stop")
        wait_for("the token to go", lambda: not alive(plant, token))


if __name__ == "__main__":
    unittest.main()
