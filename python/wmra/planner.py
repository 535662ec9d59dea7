"""A wmra planner is one function: :func:`serve` runs ``plan(admission)`` on the bus.

``plan`` receives an :class:`Admission` (the goal and the state it takes effect at) and returns
a ``wmra.v1.Trajectory`` (see :mod:`wmra.trajectory`), optionally with a ``wmra.v1.PlanInfo``
as ``(trajectory, info)``, or raises :class:`Reject` (or returns a ``wmra.v1.Rejection``).
Everything else of the contract (docs/planners.md) is done here:

- keys of run ``run``: subscriber ``admission/<name>``, queryable ``plan/history/<name>`` (and
  ``planners/<name>`` with the optional ``PlannerInfo``), declared *before* the liveliness
  token ``alive/planner/<name>`` (a plant that sees the token may send the Admission at once);
  PlanResults on its own key ``plan/<name>``; Events on ``event/planner``;
- each PlanResult's header (schema 2, source ``planner/<name>``, the Admission's epoch), its
  goal id and step;
- a repeated Admission (same epoch, goal and step: the plant re-sent the state) gets the
  identical PlanResult again, without calling ``plan``; a goal admitted again at another step
  is ignored with a ``readmitted_goal`` Event;
- the history of the last :data:`KEPT_EPOCHS` run epochs, for the queryable;
- an exception in ``plan`` becomes a ``planner_error`` Rejection (the goal ends at once
  instead of after the dynamics service's ``plan_timeout``); every rejection is also an Event;
- ``plan_refused`` Events of the dynamics service naming one of our goals are logged (that is
  where a planner reads why its PlanResult broke the contract);
- SIGTERM and Ctrl-C end :func:`serve` cleanly (token first, then the session).

:class:`Book` is that logic without Zenoh (unit-tested); :func:`serve` wires it to a session.
"""

from __future__ import annotations

import argparse
import json
import logging
import queue
import signal
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Callable, Union

import numpy as np

from wmra.topics import DEFAULT_RUN, PLANNER, Topics, validate_name
from wmra.v1 import wmra_pb2 as pb

SCHEMA_VERSION = 2
"""The schema this package speaks (``Header.schema``)."""
KEPT_EPOCHS = 8
"""Run epochs whose results the history keeps (as the Rust planner)."""
MAX_REJECTION_CODE = 64
MAX_REJECTION_REASON = 4096

log = logging.getLogger("wmra.planner")


class Reject(Exception):
    """Raise from ``plan`` to refuse a goal: ``code`` (1..=64 characters, e.g.
    ``out_of_reach``, ``joint_limit``) and a ``reason`` naming the field or joint, its value
    and the bound (at most 4096 characters)."""

    def __init__(self, code: str, reason: str):
        super().__init__(f"{code}: {reason}")
        self.code = code
        self.reason = reason


@dataclass(frozen=True)
class Admission:
    """A goal as the plant admitted it. ``q``, ``qd`` at ``step`` (time ``t``, s): numpy
    arrays ``[theta1, theta2, theta3, y_b]``; ``goal``: the ``wmra.v1.Goal`` (``target``,
    ``duration`` when set, ``options``, ``via``); ``message``: the Admission itself."""

    epoch: int
    step: int
    t: float
    q: np.ndarray
    qd: np.ndarray
    goal: pb.Goal
    message: pb.Admission

    @property
    def goal_id(self) -> int:
        return self.goal.id

    @property
    def target(self) -> np.ndarray:
        """Tool target, frame 0, m."""
        g = self.goal.target
        return np.array([g.x, g.y, g.z])

    @property
    def duration(self) -> float | None:
        """The goal's motion duration, s, or None (the planner picks one)."""
        return self.goal.duration if self.goal.HasField("duration") else None


PlanFn = Callable[[Admission], Union[pb.Trajectory, tuple, pb.Rejection]]


def header(source: str, epoch: int = 0) -> pb.Header:
    return pb.Header(schema=SCHEMA_VERSION, source=source, epoch=epoch)


def _event(source: str, severity: int, code: str, message: str, goal_id=0, step=None, t=None):
    ev = pb.Event(
        header=header(source), severity=severity, source=PLANNER, code=code,
        message=message, goal_id=goal_id,
    )
    if step is not None:
        ev.step, ev.t = step, t
    return ev


class Book:
    """The planner's state, a function of the admissions received: every PlanResult published,
    per epoch. :meth:`on_admission` returns the messages to publish, in order."""

    def __init__(self, name: str, plan: PlanFn):
        self.name = validate_name(name, "planner name")
        self.source = f"{PLANNER}/{name}"
        self.plan = plan
        self.epochs: dict[int, dict[int, pb.PlanResult]] = {}  # insertion-ordered

    def history(self) -> list[pb.PlanResult]:
        """Every result published, oldest kept epoch first, each in publication order."""
        return [r for e in self.epochs.values() for r in e.values()]

    def knows(self, goal_id: int) -> bool:
        return any(goal_id in e for e in self.epochs.values())

    def _epoch(self, epoch: int) -> dict[int, pb.PlanResult]:
        if epoch not in self.epochs:
            if len(self.epochs) >= KEPT_EPOCHS:
                del self.epochs[next(iter(self.epochs))]
            self.epochs[epoch] = {}
        return self.epochs[epoch]

    def _warn(self, code, message, goal_id=0, step=None, t=None):
        log.warning("%s: %s", code, message)
        return _event(self.source, pb.SEVERITY_WARN, code, message, goal_id, step, t)

    def on_admission(self, payload: bytes) -> list:
        """A received Admission's bytes -> PlanResults and Events to publish."""
        try:
            a = pb.Admission.FromString(payload)
        except Exception as e:  # noqa: BLE001 - any decode failure is refused the same way
            return [self._warn("decode_error", f"refused an Admission: not valid protobuf: {e}")]
        if not a.HasField("header") or a.header.schema != SCHEMA_VERSION:
            got = a.header.schema if a.HasField("header") else "missing"
            return [self._warn("schema_mismatch", f"Admission.header.schema = {got}, "
                               f"this planner speaks schema {SCHEMA_VERSION}")]
        source = a.header.source
        if not (source.startswith("plant/") and len(source) > len("plant/")):
            return [self._warn("foreign_source", f"Admission.header.source = {source!r}: only "
                               "the plant sends Admissions (\"plant/<instance>\" expected)")]
        newest = max(self.epochs, default=None)
        if newest is not None and a.header.epoch < newest:
            # Runs on one run id follow each other with growing epochs: an earlier run's
            # Admission would only push the run's results out of the history.
            return [self._warn("stale_admission", f"Admission {a.step} of epoch "
                               f"{a.header.epoch}, an earlier run's than epoch {newest}: ignored",
                               step=a.step, t=a.t)]
        # The plant checked the goal (wmra_proto::valid); only what we rely on is looked at.
        if not a.HasField("goal") or a.goal.id == 0 or len(a.q) != 4 or len(a.qd) != 4:
            return [self._warn("invalid_admission", f"refused Admission {a.step}: no goal, "
                               "goal id 0, or q/qd without 4 entries", step=a.step, t=a.t)]
        if (a.goal.planner or "default") != self.name:
            return []  # not ours (only a wildcard put reaches this key with another's goal)
        gid, epoch = a.goal.id, a.header.epoch
        done = self._epoch(epoch).get(gid)
        if done is not None:
            if done.step == a.step:
                return [done]  # the plant re-sent the state: the same result again
            return [self._warn("readmitted_goal", f"goal {gid} was planned at step {done.step}, "
                               f"an Admission at step {a.step} admits it again: ignored",
                               gid, a.step, a.t)]
        adm = Admission(epoch, a.step, a.t, np.array(a.q), np.array(a.qd), a.goal, a)
        started = time.perf_counter()
        result = pb.PlanResult(header=header(self.source, epoch), goal_id=gid, step=a.step)
        out = [result]
        rejection = self._fill(result, adm)
        if rejection is not None:
            result.ClearField("info")
            code, reason = rejection[0][:MAX_REJECTION_CODE] or "rejected", rejection[1]
            result.rejected.CopyFrom(pb.Rejection(code=code, reason=reason[:MAX_REJECTION_REASON]))
            out.append(_event(self.source, pb.SEVERITY_ERROR, code,
                              f"goal {gid} rejected: {reason}"[:MAX_REJECTION_REASON],
                              gid, a.step, a.t))
        ms = (time.perf_counter() - started) * 1e3
        if result.HasField("trajectory"):
            segs = result.trajectory.segments
            log.info("goal %d (epoch %d, step %d): %d segments, %.3f s, planned in %.1f ms",
                     gid, epoch, a.step, len(segs), segs[-1].t0 + segs[-1].duration - a.t, ms)
        else:
            log.warning("goal %d (epoch %d, step %d) rejected: %s: %s",
                        gid, epoch, a.step, result.rejected.code, result.rejected.reason)
        self._epoch(epoch)[gid] = result
        return out

    def _fill(self, result: pb.PlanResult, adm: Admission):
        """Run ``plan`` into ``result``; returns ``(code, reason)`` when it is a rejection."""
        try:
            answer = self.plan(adm)
            if isinstance(answer, tuple):
                answer, info = answer
                result.info.CopyFrom(info)
            if isinstance(answer, pb.Rejection):
                raise Reject(answer.code, answer.reason)
            if not isinstance(answer, pb.Trajectory):
                raise TypeError(f"plan returned {type(answer).__name__}, expected a "
                                "wmra.v1.Trajectory or a wmra.v1.Rejection")
            result.trajectory.CopyFrom(answer)
            return None
        except Reject as e:
            return (e.code, e.reason)
        except Exception as e:  # noqa: BLE001 - a failing plan ends its goal, not the planner
            log.error("plan(goal %d) raised:\n%s", adm.goal_id, traceback.format_exc())
            return ("planner_error", "".join(traceback.format_exception_only(e)).strip())

    def on_event(self, payload: bytes) -> None:
        """Log a ``plan_refused`` Event about one of our goals (the dynamics service's word on
        why our PlanResult broke the contract)."""
        try:
            ev = pb.Event.FromString(payload)
        except Exception:  # noqa: BLE001 - not ours to judge
            return
        if ev.code == "plan_refused" and self.knows(ev.goal_id):
            log.error("the %s service refused our plan for goal %d: %s",
                      ev.source, ev.goal_id, ev.message)


def zenoh_config(connect=(), listen=(), mode: str = "peer", multicast_scouting: bool = True,
                 config_file: str | None = None):
    """A ``zenoh.Config`` from the same flags as the Rust services (``wmra_bus::ZenohArgs``)."""
    import zenoh

    cfg = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    if mode:
        cfg.insert_json5("mode", json.dumps(mode))
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen:
        cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if not multicast_scouting:
        cfg.insert_json5("scouting/multicast/enabled", "false")
    return cfg


def serve(run: str, name: str, plan: PlanFn, *, connect=(), listen=(), mode: str = "peer",
          multicast_scouting: bool = True, config_file: str | None = None,
          info: pb.PlannerInfo | None = None, stop: threading.Event | None = None) -> None:
    """Answer the Admissions of run ``run`` addressed to planner ``name`` with ``plan`` until
    SIGTERM / SIGINT (when called from the main thread) or ``stop`` is set. ``info``, when
    given, is served on ``planners/<name>`` (its header and name are filled in)."""
    import zenoh

    topics, book = Topics(run), Book(name, plan)
    info_key = topics.planner_info(name)
    if info is not None:
        described, info = info, pb.PlannerInfo()
        info.CopyFrom(described)
        info.header.CopyFrom(header(book.source))
        info.name = name
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.set())
    inbox: queue.Queue = queue.Queue()
    history_key = topics.plan_history(name)
    session = zenoh.open(zenoh_config(connect, listen, mode, multicast_scouting, config_file))
    try:
        pubs = {
            k: session.declare_publisher(k, congestion_control=zenoh.CongestionControl.BLOCK,
                                         express=True)
            for k in (topics.plan(name), topics.event_from(PLANNER))
        }
        declared = [
            session.declare_subscriber(topics.admission(name),
                                       lambda s: inbox.put(("admission", s.payload.to_bytes()))),
            # The dynamics service's word on our plans (``plan_refused``), on its own key.
            session.declare_subscriber(topics.event_from("dynamics"),
                                       lambda s: inbox.put(("event", s.payload.to_bytes()))),
            session.declare_queryable(history_key, lambda q: inbox.put(("history", q))),
        ]
        if info is not None:
            declared.append(session.declare_queryable(info_key, lambda q: inbox.put(("info", q))))
        # Last: a plant that sees the token may admit a goal at once.
        token = session.liveliness().declare_token(topics.alive(PLANNER, name))
        log.info("planner %r ready on run %r (%s)", name, run, topics.admission(name))
        while not stop.is_set():
            try:
                kind, item = inbox.get(timeout=0.1)
            except queue.Empty:
                continue
            if kind == "admission":
                for msg in book.on_admission(item):
                    key = (topics.plan(name) if isinstance(msg, pb.PlanResult)
                           else topics.event_from(PLANNER))
                    pubs[key].put(msg.SerializeToString())
            elif kind == "event":
                book.on_event(item)
            elif kind == "history":
                with item as query:
                    for r in book.history():
                        query.reply(history_key, r.SerializeToString())
            else:
                with item as query:
                    query.reply(info_key, info.SerializeToString())
        log.info("planner %r stopping", name)
        token.undeclare()
        for d in declared + list(pubs.values()):
            d.undeclare()
    finally:
        session.close()


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    """The Zenoh flags of every wmra service: --config, -e/--connect, -l/--listen, --mode,
    --no-multicast-scouting, --run."""
    parser.add_argument("--config", metavar="FILE.json5", help="a Zenoh configuration file")
    parser.add_argument("-e", "--connect", action="append", default=[], metavar="ENDPOINT",
                        help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    parser.add_argument("-l", "--listen", action="append", default=[], metavar="ENDPOINT",
                        help="endpoint to listen on (repeatable)")
    parser.add_argument("--mode", choices=["peer", "client", "router"], default="peer")
    parser.add_argument("--no-multicast-scouting", action="store_true",
                        help="use the explicit endpoints only")
    parser.add_argument("--run", default=DEFAULT_RUN, metavar="ID",
                        help="run id: keys are wmra/<run>/...")


def serve_args(args: argparse.Namespace, name: str, plan: PlanFn,
               info: pb.PlannerInfo | None = None) -> None:
    """:func:`serve` with the flags of :func:`add_zenoh_arguments`."""
    serve(args.run, name, plan, connect=args.connect, listen=args.listen, mode=args.mode,
          multicast_scouting=not args.no_multicast_scouting, config_file=args.config, info=info)

