#!/usr/bin/env python3
"""Evaluate the wmra dynamics with Pinocchio, for cross-checking the Rust closed form.

    python3 tools/pinocchio_check.py INPUT.json [OUTPUT.json]

INPUT.json:

    {
      "urdf": "path/to/wmra.urdf",
      "gravity": [gx, gy, gz],               # frame 0 (the URDF root); default [0, 0, -9.81]
      "states": [{"q": [4], "qd": [4], "qdd": [4]}, ...]
    }

with every vector in OUR order Theta = [theta1, theta2, theta3, y_b]. The URDF's joints are found
by name (`theta1`, `theta2`, `theta3`, `y_b`), whatever order Pinocchio gives them; a
`continuous` joint (nq = 2) is fed (cos, sin).

OUTPUT.json (stdout when no path is given), again in our order:

    {
      "pinocchio_version": "4.1.0",
      "results": [{"M": [[4]x4], "V": [4], "G": [4], "tau": [4]}, ...]
    }

M from crba (symmetrised from its upper triangle), G from computeGeneralizedGravity,
V = nonLinearEffects - G, tau from rnea.
"""

from __future__ import annotations

import json
import sys

import numpy as np

JOINTS = ["theta1", "theta2", "theta3", "y_b"]
INSTALL_HINT = "pip install pin==4.1.0"


def main(argv: list[str]) -> int:
    if len(argv) not in (2, 3):
        print(__doc__, file=sys.stderr)
        return 2
    try:
        import pinocchio as pin
    except ImportError as e:
        print(f"pinocchio is not importable ({e}); install it with `{INSTALL_HINT}`", file=sys.stderr)
        return 3

    with open(argv[1]) as f:
        spec = json.load(f)
    model = pin.buildModelFromUrdf(spec["urdf"])
    model.gravity.linear = np.array(spec.get("gravity", [0.0, 0.0, -9.81]), dtype=float)
    data = model.createData()
    if model.nv != len(JOINTS):
        raise SystemExit(f"expected {len(JOINTS)} degrees of freedom, the URDF has {model.nv}")

    # Where each of our coordinates lives in Pinocchio's q and v.
    slots = []
    for name in JOINTS:
        if not model.existJointName(name):
            raise SystemExit(f"URDF has no joint named {name!r}: {list(model.names)}")
        j = model.joints[model.getJointId(name)]
        if j.nv != 1 or j.nq not in (1, 2):
            raise SystemExit(f"joint {name!r} has nq={j.nq}, nv={j.nv}; expected one DOF")
        slots.append((j.idx_q, j.nq, j.idx_v))
    perm = [v for _, _, v in slots]  # our index -> Pinocchio's velocity index

    def to_pin_q(q):
        out = pin.neutral(model)
        for value, (iq, nq, _) in zip(q, slots):
            if nq == 1:
                out[iq] = value
            else:
                out[iq : iq + 2] = [np.cos(value), np.sin(value)]
        return out

    def to_pin_v(v):
        out = np.zeros(model.nv)
        out[perm] = v
        return out

    results = []
    for s in spec["states"]:
        q = to_pin_q(s["q"])
        v = to_pin_v(s["qd"])
        a = to_pin_v(s["qdd"])
        tau = pin.rnea(model, data, q, v, a).copy()
        m = pin.crba(model, data, q).copy()
        m = np.triu(m) + np.triu(m, 1).T
        nle = pin.nonLinearEffects(model, data, q, v).copy()
        g = pin.computeGeneralizedGravity(model, data, q).copy()
        results.append(
            {
                "M": m[np.ix_(perm, perm)].tolist(),
                "V": (nle - g)[perm].tolist(),
                "G": g[perm].tolist(),
                "tau": tau[perm].tolist(),
            }
        )
    out = {"pinocchio_version": pin.__version__, "results": results}
    text = json.dumps(out)
    if len(argv) == 3:
        with open(argv[2], "w") as f:
            f.write(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
