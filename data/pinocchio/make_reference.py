#!/usr/bin/env python3
"""Pinocchio reference values for every arm rbfst ships (and a URDF with a gripper on fixed
joints after tool0): M, nle, g, tau (RNEA) and the tool0 pose at seeded states, armature 0.

    python3 data/pinocchio/make_reference.py [--out DIR] [NAME ...]

writes DIR/NAME.json (default DIR: data/pinocchio). Needs `pip install pin` (PyPI's Pinocchio).
The tests compare rbfst's loader and `rbfst dynamics --urdf` with the committed files; one
test (rbfst-urdf, tests/pinocchio_live.rs) reruns this script and compares its output with them.
"""
import argparse
import hashlib
import json
import math
import os
import random
import sys

import numpy as np
import pinocchio as pin

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.dirname(HERE)
ARMS = ["ur10", "ur3e", "ur5e", "ur10e", "ur16e", "ur20", "ur30", "ur5e_gripper"]
SEED = 20261223
N_RANDOM = 10


def states(rng):
    yield "zero", [0.0] * 6, [0.0] * 6, [0.0] * 6
    for k in range(N_RANDOM):
        q = [rng.uniform(-math.pi, math.pi) for _ in range(6)]
        qd = [rng.uniform(-2.0, 2.0) for _ in range(6)]
        qdd = [rng.uniform(-5.0, 5.0) for _ in range(6)]
        yield f"random_{k}", q, qd, qdd


def configuration(model, q):
    """Joint angles (rad) to Pinocchio's q: a continuous joint's is (cos, sin)."""
    x = pin.neutral(model)
    for i, j in enumerate(model.joints[1:]):
        if j.nq == 2:
            x[j.idx_q], x[j.idx_q + 1] = math.cos(q[i]), math.sin(q[i])
        else:
            x[j.idx_q] = q[i]
    return x


def reference(name):
    path = os.path.join(DATA, f"{name}.urdf")
    text = open(path, "rb").read()
    model = pin.buildModelFromXML(text.decode())
    assert model.nv == 6, f"{name}: nv = {model.nv}"
    data = model.createData()
    tool = model.getFrameId("tool0")
    cases = []
    for label, q, qd, qdd in states(random.Random(SEED)):
        x, v, a = configuration(model, q), np.array(qd), np.array(qdd)
        m = pin.crba(model, data, x)
        m = np.triu(m) + np.triu(m, 1).T
        nle = pin.nonLinearEffects(model, data, x, v).copy()
        g = pin.computeGeneralizedGravity(model, data, x).copy()
        tau = pin.rnea(model, data, x, v, a).copy()
        pin.framesForwardKinematics(model, data, x)
        pose = data.oMf[tool]
        cases.append({
            "label": label, "q": q, "qd": qd, "qdd": qdd,
            "mass_matrix": m.tolist(), "nonlinear_effects": nle.tolist(), "gravity": g.tolist(), "tau_rnea": tau.tolist(),
            "tool0": {"position": pose.translation.tolist(), "rotation": pose.rotation.tolist()},
        })
    joints = [model.names[i] for i in range(1, model.njoints)]
    meta = {
        "generator": "data/pinocchio/make_reference.py",
        "pinocchio_version": pin.__version__,
        "numpy_version": np.__version__,
        "python_version": sys.version.split()[0],
        "urdf_file": f"data/{name}.urdf",
        "urdf_sha256": hashlib.sha256(text).hexdigest(),
        "loader": "pinocchio.buildModelFromXML (fixed base, no free-flyer; fixed joints merged by Pinocchio)",
        "joint_names": joints,
        "joint_types": [model.joints[i].shortname() for i in range(1, model.njoints)],
        "armature": "0 (the URDF's own dynamics; rbfst adds SPEC's 0.1 kg m^2 by definition: M + 0.1 I, tau + 0.1 qdd)",
        "seed": SEED,
        "sampling": "python random.Random(seed): q ~ U[-pi,pi] rad, qd ~ U[-2,2] rad/s, qdd ~ U[-5,5] rad/s^2, after a zero state",
        "fk": "tool0 frame in the URDF's root link frame; rotation maps tool0 coordinates to root coordinates",
        "matrix_layout": "row-major: list of rows",
        "gravity": model.gravity.linear.tolist(),
    }
    return {"meta": meta, "cases": cases}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=HERE)
    ap.add_argument("names", nargs="*", default=ARMS)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    for name in args.names:
        with open(os.path.join(args.out, f"{name}.json"), "w") as f:
            json.dump(reference(name), f, indent=1)
            f.write("\n")


if __name__ == "__main__":
    main()
