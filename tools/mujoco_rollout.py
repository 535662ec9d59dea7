#!/usr/bin/env python3
"""Time MuJoCo's batched `mujoco.rollout` on our arm, for comparison with `wmra sweep`.

    python3 tools/mujoco_rollout.py [--urdf FILE | --wmra BIN] [--runs N] [--steps S]
                                    [--threads T] [--dt 0.001] [--control gravity|zero]
                                    [--contacts] [--json]

The model is the URDF that `wmra urdf` exports (loaded as tools/mujoco_check.py does:
`MjModel.from_xml_string`), integrated with MuJoCo's RK4 at dt (1 ms) — the same integrator
and step as the wmra plant. N rollouts of S steps each (the sweep's run count and its mean
steps per run, so both do the same number of steps) start from the plant's home pose
[90 deg, 45 deg, 90 deg, 0 m] at rest, open loop: `gravity` applies the constant generalised
force that holds the home pose (MuJoCo's own qfrc_bias there, as qfrc_applied), `zero` applies
nothing (the arm falls onto its limits). Contacts are off unless --contacts (the wmra plant has
none; its joint limits are end-stop springs, MuJoCo's are constraints, inactive inside the
range). T threads (default: every core) share the rollouts through `mujoco.rollout.Rollout`.

Prints one line with the rollout count, steps, wall seconds, steps/s and µs per step (the
wall time of the rollouts only: loading and allocation excluded), or that as one JSON object
with --json. This is an open-loop plant step; a `wmra sweep` step also plans, runs the
computed-torque controller, checks the command and measures the run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

JOINTS = ["theta1", "theta2", "theta3", "y_b"]
HOME = [math.pi / 2, math.pi / 4, math.pi / 2, 0.0]
INSTALL_HINT = "pip install mujoco==4.0.1"


def parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_mutually_exclusive_group()
    src.add_argument("--urdf", help="URDF file (default: the output of `wmra urdf`)")
    src.add_argument("--wmra", default="wmra", help="wmra executable to export the URDF with (default: wmra on PATH)")
    p.add_argument("--runs", type=int, default=2048, help="rollouts (default 2048)")
    p.add_argument("--steps", type=int, default=2000, help="steps per rollout (default 2000)")
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="threads (default: every core)")
    p.add_argument("--dt", type=float, default=0.001, help="time step, s (default 0.001)")
    p.add_argument("--control", choices=["gravity", "zero"], default="gravity")
    p.add_argument("--chunk", type=int, default=64, help="rollouts per call (bounds the state buffer)")
    p.add_argument("--contacts", action="store_true", help="keep MuJoCo's contacts on")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    for name in ("runs", "steps", "threads", "chunk"):
        if getattr(a, name) < 1:
            p.error(f"--{name} {getattr(a, name)}: must be >= 1")
    if not (0.0 < a.dt <= 0.1):
        p.error(f"--dt {a.dt}: must be in (0, 0.1]")
    return a


def urdf_text(a: argparse.Namespace) -> str:
    if a.urdf:
        with open(a.urdf) as f:
            return f.read()
    return subprocess.run([a.wmra, "urdf"], check=True, capture_output=True, text=True).stdout


def main(argv: list[str]) -> int:
    a = parse(argv)
    try:
        import mujoco
        from mujoco import rollout
    except ImportError as e:
        print(f"mujoco is not importable ({e}); install it with `{INSTALL_HINT}`", file=sys.stderr)
        return 3
    model = mujoco.MjModel.from_xml_string(urdf_text(a))
    if model.nv != len(JOINTS):
        raise SystemExit(f"expected {len(JOINTS)} degrees of freedom, MuJoCo built {model.nv}")
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    model.opt.timestep = a.dt
    if not a.contacts:
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)

    data = mujoco.MjData(model)
    qadr = [model.joint(n).qposadr[0] for n in JOINTS]
    vadr = [model.joint(n).dofadr[0] for n in JOINTS]
    for i, q in enumerate(HOME):
        data.qpos[qadr[i]] = q
    mujoco.mj_forward(model, data)
    hold = np.zeros(model.nv)
    if a.control == "gravity":
        hold[vadr] = data.qfrc_bias[vadr]

    spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    x0 = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, x0, spec)
    cspec = int(mujoco.mjtState.mjSTATE_QFRC_APPLIED)
    control = hold.reshape(1, 1, model.nv)  # tiled over rollouts and steps

    datas = [mujoco.MjData(model) for _ in range(a.threads)]
    chunk = min(a.chunk, a.runs)
    state = np.empty((chunk, a.steps, x0.size))
    initial = np.tile(x0, (chunk, 1))
    done = 0
    with rollout.Rollout(nthread=a.threads) as r:
        # One untimed warm-up call (thread pool start, first-touch of the buffers).
        r.rollout(model, datas, initial[:1], control, control_spec=cspec, nstep=min(a.steps, 10))
        start = time.perf_counter()
        while done < a.runs:
            n = min(chunk, a.runs - done)
            r.rollout(model, datas, initial[:n], control, control_spec=cspec, nstep=a.steps, state=state[:n])
            done += n
        wall = time.perf_counter() - start
    steps = a.runs * a.steps
    # Where the open-loop arm ended (a sanity check: with gravity it stays near home).
    qend = state[min(chunk, a.runs) - 1, -1, 1 : 1 + model.nq]
    drift = float(np.max(np.abs(qend[qadr] - np.array(HOME))))
    out = {
        "mujoco_version": mujoco.__version__,
        "rollouts": a.runs,
        "steps_per_rollout": a.steps,
        "steps": steps,
        "threads": a.threads,
        "dt": a.dt,
        "control": a.control,
        "contacts": a.contacts,
        "seconds": wall,
        "rollouts_per_s": a.runs / wall,
        "steps_per_s": steps / wall,
        "us_per_step": wall * 1e6 / steps,
        "max_drift_from_home": drift,
    }
    if a.json:
        print(json.dumps(out))
    else:
        print(
            f"mujoco {out['mujoco_version']} rollout: {a.runs} rollouts x {a.steps} steps = {steps} steps "
            f"in {wall:.3f} s on {a.threads} threads: {out['rollouts_per_s']:.0f} rollouts/s, "
            f"{out['steps_per_s']:.0f} steps/s, {out['us_per_step']:.3f} µs/step "
            f"(RK4, dt {a.dt}, {a.control} control; max |q - home| at the end {drift:.2e})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
