#!/usr/bin/env python3
"""Evaluate the wmra dynamics with MuJoCo from the URDF export, for cross-checking.

    python3 tools/mujoco_check.py INPUT.json [OUTPUT.json]

INPUT.json: {"urdf": PATH, "states": [{"q": [4], "qd": [4], "tau": [4]}, ...]} with every
vector in OUR order [theta1, theta2, theta3, y_b]; joints are found by name.

OUTPUT.json (stdout when no path is given), in our order:
    {"mujoco_version": "...", "nbody": N,
     "results": [{"M": [[4]x4], "bias": [4], "qacc": [4]}, ...]}
M from mj_fullM, bias = qfrc_bias (C qd + G), qacc = forward dynamics under qfrc_applied = tau.
"""

from __future__ import annotations

import json
import sys

import numpy as np

JOINTS = ["theta1", "theta2", "theta3", "y_b"]
INSTALL_HINT = "pip install mujoco==4.0.1"


def main(argv: list[str]) -> int:
    if len(argv) not in (2, 3):
        print(__doc__, file=sys.stderr)
        return 2
    try:
        import mujoco
    except ImportError as e:
        print(f"mujoco is not importable ({e}); install it with `{INSTALL_HINT}`", file=sys.stderr)
        return 3
    with open(argv[1]) as f:
        spec = json.load(f)
    with open(spec["urdf"]) as f:
        model = mujoco.MjModel.from_xml_string(f.read())
    data = mujoco.MjData(model)
    if model.nv != len(JOINTS):
        raise SystemExit(f"expected {len(JOINTS)} degrees of freedom, MuJoCo built {model.nv}")
    qadr = [model.joint(n).qposadr[0] for n in JOINTS]
    vadr = [model.joint(n).dofadr[0] for n in JOINTS]
    results = []
    full = np.zeros((model.nv, model.nv))
    for s in spec["states"]:
        mujoco.mj_resetData(model, data)
        for i in range(4):
            data.qpos[qadr[i]] = s["q"][i]
            data.qvel[vadr[i]] = s["qd"][i]
            data.qfrc_applied[vadr[i]] = s["tau"][i]
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        results.append(
            {
                "M": full[np.ix_(vadr, vadr)].tolist(),
                "bias": data.qfrc_bias[vadr].tolist(),
                "qacc": data.qacc[vadr].tolist(),
            }
        )
    out = {"mujoco_version": mujoco.__version__, "nbody": int(model.nbody), "results": results}
    text = json.dumps(out)
    if len(argv) == 3:
        with open(argv[2], "w") as f:
            f.write(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
