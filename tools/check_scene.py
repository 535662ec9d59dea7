#!/usr/bin/env python3
"""Signed distances of shape pairs with coal (Pinocchio's collision library), for the
cross-check of wmra_model::scene (crates/model/tests/scene_coal.rs).

    python3 tools/check_scene.py INPUT.json OUTPUT.json

INPUT: {"cases": [{"a": SHAPE, "b": SHAPE}, ...]} with SHAPE one of
  {"kind": "box", "half_extents": [x, y, z], ...}, {"kind": "sphere", "radius": r, ...},
  {"kind": "capsule", "radius": r, "half_length": h, ...},
  {"kind": "cylinder", "radius": r, "half_height": h, ...},
each with its pose in frame 0: "t": [x, y, z] (m) and "q": [x, y, z, w] (unit quaternion).
Capsules and cylinders have their axis along local z, as in coal.

OUTPUT: {"coal": VERSION, "distance": [...], "p1": [[x, y, z], ...], "p2": [...]}: coal's
signed distance (negative: penetration depth, from its EPA) and nearest points per case.
"""
import json
import sys

import coal
import numpy as np


def geometry(s):
    k = s["kind"]
    if k == "box":
        return coal.Box(*(2.0 * np.array(s["half_extents"])))
    if k == "sphere":
        return coal.Sphere(s["radius"])
    if k == "capsule":
        return coal.Capsule(s["radius"], 2.0 * s["half_length"])
    if k == "cylinder":
        return coal.Cylinder(s["radius"], 2.0 * s["half_height"])
    raise ValueError(f"unknown shape kind {k!r}")


def transform(s):
    x, y, z, w = s["q"]
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    return coal.Transform3s(r, np.array(s["t"], dtype=float))


def main():
    with open(sys.argv[1]) as f:
        cases = json.load(f)["cases"]
    req = coal.DistanceRequest()
    req.enable_nearest_points = True
    req.enable_signed_distance = True
    # Tight tolerances: the comparison is to 1e-9 m (the defaults stop GJK at 1e-6).
    req.gjk_tolerance = 1e-14
    req.epa_tolerance = 1e-14
    req.gjk_max_iterations = 1000
    req.epa_max_iterations = 1000
    out = {"coal": coal.__version__, "distance": [], "p1": [], "p2": []}
    for c in cases:
        res = coal.DistanceResult()
        d = coal.distance(
            geometry(c["a"]), transform(c["a"]), geometry(c["b"]), transform(c["b"]), req, res
        )
        out["distance"].append(float(d))
        out["p1"].append([float(v) for v in res.getNearestPoint1()])
        out["p2"].append([float(v) for v in res.getNearestPoint2()])
    with open(sys.argv[2], "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
