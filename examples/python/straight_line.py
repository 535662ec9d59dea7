"""Planner `line`: the tool moves along the straight Cartesian line from where it is at the
admission to Goal.target, the track (y_b) held where it is.

Samples of the line, timed by a smooth profile so that the tool starts and stops at rest, are
solved with the closed-form IK on the branch continuous with the admission's q; the joint path
is the C1 cubic Hermite pieces through those points (velocities by finite differences). The
duration is Goal.duration, or the shortest that keeps every joint at 80 % of its velocity
limit. A sample without a solution within the joint limits rejects the goal, naming it.

    pip install ./python
    python examples/python/straight_line.py --run demo -l tcp/127.0.0.1:17451 \
        -e tcp/127.0.0.1:17450 --no-multicast-scouting
"""

import argparse
import logging

import numpy as np

from wmra import Reject, arm, trajectory
from wmra.planner import add_zenoh_arguments, serve_args
from wmra.v1 import wmra_pb2 as pb

SPEED_FRACTION = 0.8  # of the velocity limits, when the goal gives no duration
MIN_DURATION = 0.25  # s


def joint_path(times, q):
    velocities = trajectory.finite_difference_velocities(times, q)
    return trajectory.hermite(times, q, velocities)


def plan_line(adm, samples):
    if adm.goal.via:
        raise Reject("unsupported", "planner `line` draws one line: Goal.via must be empty")
    start, end = arm.tool_position(adm.q), adm.target
    tau = np.linspace(0.0, 1.0, samples + 1)  # normalised time of each sample
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)  # position along the line, at rest at both ends
    q = [adm.q]
    for k, sk in enumerate(s[1:], start=1):
        p = start + sk * (end - start)
        try:
            q.append(arm.solve_near(p, adm.q[3], q[-1]))
        except arm.IkError as e:
            at = f"({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m"
            raise Reject(e.code, f"Goal.target: line sample {k}/{samples} at {at}: {e}") from None
    q = np.array(q)
    # Speeds scale as 1/duration: the peaks of the path timed over 1 s give the shortest one.
    need = trajectory.peak_speeds(joint_path(tau, q)) / arm.VELOCITY_LIMITS
    j = int(np.argmax(need))
    duration = adm.duration or max(MIN_DURATION, need[j] / SPEED_FRACTION)
    if need[j] > duration:
        speed = need[j] * arm.VELOCITY_LIMITS[j] / duration
        raise Reject("speed_limit", f"Goal.duration = {duration} s: {arm.JOINT_NAMES[j]} would "
                     f"reach {speed:.3f} (limit {arm.VELOCITY_LIMITS[j]:.3f}); needs >= "
                     f"{need[j]:.3f} s")
    timing = pb.PlanInfo(timing="goal" if adm.duration else "velocity_limits")
    return trajectory.trajectory(joint_path(adm.t + duration * tau, q), q[-1]), timing


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_zenoh_arguments(p)
    p.add_argument("--name", default="line", help="planner name (Goal.planner)")
    p.add_argument("--samples", type=int, default=64, help="line samples = segments (1..1024)")
    args = p.parse_args()
    if not 1 <= args.samples <= trajectory.MAX_SEGMENTS:
        p.error(f"--samples {args.samples}: must be 1..{trajectory.MAX_SEGMENTS}")
    logging.basicConfig(level=logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    info = pb.PlannerInfo(description=f"straight tool line to the target, track held; "
                          f"{args.samples} IK samples, C1 cubic Hermite", fixed_duration=True)
    serve_args(args, args.name, lambda adm: plan_line(adm, args.samples), info)


if __name__ == "__main__":
    main()
