#!/usr/bin/env python3
"""FMPy as the master of wmra's FMUs (`wmra fmu`): what tests/fmu.rs asks of them.

Each subcommand prints one JSON object on stdout (floats as their IEEE 754 bits, or as
float.hex(), where they are compared bit for bit) and exits 0 when FMPy could run it; the Rust test judges the figures.

  validate FMU...                          fmpy's validate_fmu problems of each FMU
  closed-loop FMU RECORD --goal X,Y,Z ...  simulate_fmu of the closed loop, every output row
                                           against the record of `wmra run --fused`
  plant FMU --steps N --kp .. --kd .. --q-ref ..
                                           the plant driven by a PD controller written here,
                                           FMPy's FMU2Slave as the master: the final q, qd
  state FMU                                get/set FMU state, two instances in one process,
                                           reset: each against a plain run, bit for bit
  errors FMU                               what the FMU says to bad calls (statuses, logger)
  rejected FMU --goal X,Y,Z                the closed loop on a goal the planner rejects
"""

import argparse
import json
import shutil
import struct
import sys
from ctypes import byref

import fmpy
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
)
from fmpy.validation import validate_fmu

try:
    from fmpy.logging import addLoggerProxy
except ImportError:  # older FMPy: the logger gets the format, not the message
    addLoggerProxy = None


class Master:
    """One FMU extracted once; instances made with a logger that keeps every message."""

    def __init__(self, fmu):
        self.md = read_model_description(fmu)
        self.dir = extract(fmu)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.messages = []
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        from ctypes import CDLL
        from ctypes.util import find_library
        libc = CDLL(find_library("c"))
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
        if addLoggerProxy is not None:
            addLoggerProxy(byref(self.callbacks))

    def _log(self, env, name, status, category, message):
        self.messages.append(
            {
                "instance": (name or b"").decode(),
                "status": status,
                "category": (category or b"").decode(),
                "message": (message or b"").decode(),
            }
        )

    def instance(self, name="a", guid=None):
        f = FMU2Slave(
            guid=guid or self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        f.instantiate(callbacks=self.callbacks, loggingOn=True)
        return f

    def set(self, f, values):
        for name, v in values.items():
            t = self.types[name]
            if t == "Real":
                f.setReal([self.vr[name]], [float(v)])
            elif t == "Integer":
                f.setInteger([self.vr[name]], [int(v)])
            elif t == "Boolean":
                f.setBoolean([self.vr[name]], [bool(v)])
            else:
                f.setString([self.vr[name]], [str(v)])

    def start(self, f, values=None):
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        self.set(f, values or {})
        f.exitInitializationMode()

    def reals(self, f):
        names = [n for n in self.outputs if self.types[n] == "Real"]
        return dict(zip(names, f.getReal([self.vr[n] for n in names])))

    def close(self):
        shutil.rmtree(self.dir, ignore_errors=True)


def bits(x):
    """The IEEE 754 bits of a double, as an unsigned integer (exact through any JSON reader)."""
    return struct.unpack("<Q", struct.pack("<d", float(x)))[0]


def hexes(d):
    return {k: float(v).hex() for k, v in d.items()}


def joints(md):
    return [v.name[2:] for v in md.modelVariables if v.name.startswith("q.")]


def cmd_validate(args):
    print(json.dumps({f: validate_fmu(f) for f in args.fmu}))


def cmd_closed_loop(args):
    lines = [json.loads(l) for l in open(args.record) if l.strip()]
    md = read_model_description(args.fmu)
    dt = args.dt
    start = {"goal.x": args.goal[0], "goal.y": args.goal[1], "goal.z": args.goal[2], "dt": dt}
    if args.duration is not None:
        start["duration"] = args.duration
    for kv in args.start or []:
        k, v = kv.split("=", 1)
        if v in ("true", "false"):
            start[k] = v == "true"
        else:
            try:
                start[k] = float(v)
            except ValueError:
                start[k] = v
    hold = args.hold
    stop = (len(lines) - 1 + hold) * dt
    result = fmpy.simulate_fmu(
        args.fmu, stop_time=stop, output_interval=dt, start_values=start, validate=True
    )
    js = joints(md)
    mismatches = []
    compared = 0
    for k, line in enumerate(lines):
        row = result[k]
        for field, key in (("q", "q"), ("qd", "qd"), ("tau", "tau")):
            for i, j in enumerate(js):
                compared += 1
                want = line[field][i]
                got = float(row[f"{key}.{j}"])
                if got != want or float(want).hex() != got.hex():
                    mismatches.append(
                        {"step": line["step"], "field": f"{field}.{j}", "record": want, "fmu": got}
                    )
    # After the record's last line the unit holds: the same state and command, done.
    last = lines[-1]
    held = True
    for r in result[len(lines):]:
        for i, j in enumerate(js):
            if float(r[f"q.{j}"]) != last["q"][i] or float(r[f"tau.{j}"]) != last["tau"][i]:
                held = False
    done = [float(r["time"]) for r in result if bool(r["done"])]
    print(
        json.dumps(
            {
                "rows": len(result),
                "lines": len(lines),
                "compared": compared,
                "mismatches": len(mismatches),
                "first_mismatches": mismatches[:5],
                "held_after_the_end": held,
                "done_from": done[0] if done else None,
                "success": bool(result[-1]["success"]),
                "time_of_row": [float(result[k]["time"]) for k in (0, 1, len(lines) - 1)],
            }
        )
    )


def cmd_plant(args):
    m = Master(args.fmu)
    js = joints(m.md)
    n = len(js)
    kp, kd, q_ref = args.kp, args.kd, args.q_ref
    if not (len(kp) == len(kd) == len(q_ref) == n):
        sys.exit(f"--kp, --kd and --q-ref need {n} entries each ({js})")
    f = m.instance()
    m.start(f, {"dt": args.dt})
    q_vr = [m.vr[f"q.{j}"] for j in js]
    qd_vr = [m.vr[f"qd.{j}"] for j in js]
    tau_vr = [m.vr[f"tau.{j}"] for j in js]
    t = 0.0
    h = args.dt * args.periods
    for k in range(args.steps):
        q = f.getReal(q_vr)
        qd = f.getReal(qd_vr)
        # The controller of the test: PD to q_ref, held over the communication step.
        tau = [kp[i] * (q_ref[i] - q[i]) - kd[i] * qd[i] for i in range(n)]
        f.setReal(tau_vr, tau)
        f.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t = (k + 1) * h
    q = f.getReal(q_vr)
    qd = f.getReal(qd_vr)
    f.terminate()
    f.freeInstance()
    m.close()
    print(
        json.dumps(
            {
                "t": t,
                "q_bits": [bits(x) for x in q],
                "qd_bits": [bits(x) for x in qd],
                "messages": m.messages,
            }
        )
    )


def trajectory(m, f, steps, h, t0):
    out = []
    t = t0
    for k in range(steps):
        f.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t = t0 + (k + 1) * h
        out.append(hexes(m.reals(f)))
    return out


def cmd_state(args):
    m = Master(args.fmu)
    dt = float(m.md.defaultExperiment.stepSize)
    h = dt * 10
    # A plain run: 40 communication steps.
    a = m.instance("plain")
    m.start(a)
    plain = trajectory(m, a, 40, h, 0.0)
    # Get the state after 15, run 25 on, set it back, run the 25 again.
    state = m.instance("state")
    m.start(state)
    first = trajectory(m, state, 15, h, 0.0)
    s = state.getFMUstate()
    on = trajectory(m, state, 25, h, 15 * h)
    state.setFMUstate(s)
    again = trajectory(m, state, 25, h, 15 * h)
    state.freeFMUstate(s)
    # Two more instances in the process, stepped in turns.
    x = m.instance("x")
    y = m.instance("y")
    m.start(x)
    m.start(y)
    tx, ty = [], []
    for k in range(40):
        tx += trajectory(m, x, 1, h, k * h)
        ty += trajectory(m, y, 1, h, k * h)
    # Reset: the same instance runs the same again.
    a.reset()
    m.start(a)
    after_reset = trajectory(m, a, 40, h, 0.0)
    for f in (a, state, x, y):
        f.terminate()
    for f in (a, state, x, y):
        f.fmi2FreeInstance(f.component)
    print(
        json.dumps(
            {
                "steps": len(plain),
                "restored_equals_first_pass": on == again,
                "state_run_equals_plain": first + on == plain,
                "two_instances_equal_plain": tx == plain and ty == plain,
                "reset_equals_plain": after_reset == plain,
                "moved": plain[0] != plain[-1],
                "errors": [x for x in m.messages if x["status"] >= 3],
            }
        )
    )
    m.close()


def expect_error(call):
    try:
        call()
    except FMICallException as e:
        return e.status
    except Exception as e:  # a failed fmi2Instantiate
        return str(e)
    return 0


def cmd_errors(args):
    m = Master(args.fmu)
    dt = float(m.md.defaultExperiment.stepSize)
    out = {}
    f = m.instance("bad")
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    out["nan_parameter"] = expect_error(lambda: f.setReal([m.vr["dt"]], [float("nan")]))
    f.exitInitializationMode()
    out["fixed_parameter_after_init"] = expect_error(lambda: f.setReal([m.vr["dt"]], [0.002]))
    out["step_of_1.5_dt"] = expect_error(
        lambda: f.doStep(currentCommunicationPoint=0.0, communicationStepSize=1.5 * dt)
    )
    out["step_at_another_time"] = expect_error(
        lambda: f.doStep(currentCommunicationPoint=1.0, communicationStepSize=dt)
    )
    out["unknown_value_reference"] = expect_error(lambda: f.getReal([100000]))
    out["a_good_step_after"] = expect_error(
        lambda: f.doStep(currentCommunicationPoint=0.0, communicationStepSize=dt)
    )
    f.terminate()
    f.fmi2FreeInstance(f.component)
    out["wrong_guid"] = expect_error(lambda: m.instance("guid", guid="{wmra_plant-0000000000000000}"))
    out["messages"] = [x["message"] for x in m.messages]
    print(json.dumps(out))
    m.close()


def cmd_rejected(args):
    m = Master(args.fmu)
    f = m.instance("rejected")
    f.setDebugLogging(False, [])
    m.start(f, {"goal.x": args.goal[0], "goal.y": args.goal[1], "goal.z": args.goal[2]})
    dt = float(m.md.defaultExperiment.stepSize)
    f.doStep(currentCommunicationPoint=0.0, communicationStepSize=dt)
    done, success = f.getBoolean([m.vr["done"], m.vr["success"]])
    f.terminate()
    f.fmi2FreeInstance(f.component)
    print(json.dumps({"done": bool(done), "success": bool(success), "messages": m.messages}))
    m.close()


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    v = sub.add_parser("validate")
    v.add_argument("fmu", nargs="+")
    c = sub.add_parser("closed-loop")
    c.add_argument("fmu")
    c.add_argument("record")
    c.add_argument("--goal", type=lambda s: [float(x) for x in s.split(",")], required=True)
    c.add_argument("--duration", type=float)
    c.add_argument("--dt", type=float, default=0.001)
    c.add_argument("--hold", type=int, default=50, help="rows past the record's end")
    c.add_argument("--start", action="append", help="NAME=VALUE start values")
    pl = sub.add_parser("plant")
    pl.add_argument("fmu")
    floats = lambda s: [float(x) for x in s.split(",")]
    pl.add_argument("--steps", type=int, required=True)
    pl.add_argument("--periods", type=int, default=1, help="control periods per step")
    pl.add_argument("--dt", type=float, default=0.001)
    pl.add_argument("--kp", type=floats, required=True)
    pl.add_argument("--kd", type=floats, required=True)
    pl.add_argument("--q-ref", type=floats, required=True)
    s = sub.add_parser("state")
    s.add_argument("fmu")
    e = sub.add_parser("errors")
    e.add_argument("fmu")
    rj = sub.add_parser("rejected")
    rj.add_argument("fmu")
    rj.add_argument("--goal", type=floats, required=True)
    args = p.parse_args()
    {
        "validate": cmd_validate,
        "closed-loop": cmd_closed_loop,
        "plant": cmd_plant,
        "state": cmd_state,
        "errors": cmd_errors,
        "rejected": cmd_rejected,
    }[args.cmd](args)


if __name__ == "__main__":
    main()
