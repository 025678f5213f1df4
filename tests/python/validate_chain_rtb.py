#!/usr/bin/env python3
"""Validates `manipulens simulate chain` on the Franka Emika Panda against the Robotics Toolbox
for Python (roboticstoolbox-python, pinned in scripts/test.sh), which did not compute it.

Draws random configurations uniformly within the joint limits (fixed seed), writes them to a
JSON file, runs

    BIN simulate chain CHAIN --q-file QFILE --direction 1,0,0 --direction 0,1,0
        --direction 0.3,-0.5,0.8 --hours 3,6,9 --json

and checks, per configuration:

* q echoed exactly, and as many configurations as were sent;
* the end frame against RTB's `fkine(q)`: position and rotation, 1e-9 absolute;
* the position rows of the geometric Jacobian against RTB's `jacob0(q)[:3, :]`, 1e-9 absolute;
* Yoshikawa's measure against RTB's `manipulability(q, method="yoshikawa", axes="trans")`,
  1e-9 relative;
* against this script's own `numpy.linalg.eigh` of J Jᵀ (J from RTB's jacob0): the radii
  (descending, 1e-9 relative), the principal axes up to sign (1e-7 absolute per component;
  skipped, and counted, for an axis whose eigenvalue lies within 1e-6·λmax of another, where
  an axis is not determined to that accuracy), and per direction the unit vector (1e-12),
  r = 1/sqrt(Σ (aᵢᵀν)²/rᵢ²), l = sqrt(νᵀ J Jᵀ ν), δr = 0.1/r, δl = 0.1/l (1e-9 relative).
  Directions are matched by label: v0, v1, v2 for the custom vectors (normalised), h3, h6, h9
  for the clock hours, ν(h) = cos(30°·h)·x − sin(30°·h)·y in the base frame.

The reference robot: `rtb.models.DH.Panda()` is Franka's modified-DH table with the flange
(d = 0.107 m) folded into link 7, so its link-7 frame is the flange; its `tool` is the hand's
centre point Tz(0.103)·Rz(−45°). The manipulens description ends at the flange, so the tool is
removed (`robot.tool = SE3()`) and nothing is composed in its place (a further Tz(0.107) would
put the end 0.107 m beyond the flange). Before comparing, the script checks that the reference
is what it claims: RTB's link table equals Franka's published table, the end frame at q = 0 is
the flange at (0.088, 0, 0.926) pointing down, and RTB's URDF Panda (a separate description,
`rtb.models.Panda()`) puts `panda_link8` (the flange) at the same pose, with the same Jacobian,
in every drawn configuration.

Usage: validate_chain_rtb.py BIN CHAIN.toml [--count N] [--seed S]
Prints a one-line summary and exits 0 when everything agrees; exits 1 with the mismatches
listed (or a missing or malformed field named), 2 when the binary fails or prints no JSON.
"""
import argparse
import importlib.metadata
import json
import math
import os
import subprocess
import sys
import tempfile

os.environ.setdefault("MPLBACKEND", "Agg")  # RTB imports matplotlib; no display here

import numpy as np  # noqa: E402
import roboticstoolbox as rtb  # noqa: E402
from spatialmath import SE3  # noqa: E402

DIRECTIONS = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.3, -0.5, 0.8)]
HOURS = [3, 6, 9]
DISPLACEMENT = 0.1

TOL_ABS = 1e-9       # position (m), rotation entries, Jacobian entries (m/rad)
TOL_REL = 1e-9       # Yoshikawa, radii, r, l, delta_r, delta_l
TOL_AXIS = 1e-7      # principal axes, per component, up to sign
TOL_VECTOR = 1e-12   # the echoed unit direction vectors
GAP_AXIS = 1e-6      # axis checked only where its eigenvalue is this far (× λmax) from the others
TOL_MODEL = 1e-12    # the reference's own consistency (DH table, URDF against DH)

# Franka Emika's published modified-DH (Craig) table for the Panda, joints 1..7, then the
# flange Tz(0.107); joint limits in radians.
FRANKA_A = [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]
FRANKA_D = [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0]
FRANKA_ALPHA = [0.0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2]
FRANKA_FLANGE_D = 0.107
FRANKA_QLIM = [(-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698),
               (-2.8973, 2.8973), (-0.0175, 3.7525), (-2.8973, 2.8973)]


class Invalid(Exception):
    """The output is missing a field or has one of the wrong form."""


def need(obj, key, where):
    if not isinstance(obj, dict):
        raise Invalid(f"{where} is not a JSON object")
    if key not in obj:
        raise Invalid(f"output lacks key '{key}' in {where}")
    return obj[key]


def number(value, where):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise Invalid(f"{where} is {value!r}, not a number")
    return float(value)


def array(value, shape, where):
    def flat(v, dims, w):
        if not dims:
            return [number(v, w)]
        if not isinstance(v, list) or len(v) != dims[0]:
            raise Invalid(f"{where} is not an array of shape {shape}: {value!r}")
        return [x for i, e in enumerate(v) for x in flat(e, dims[1:], f"{w}[{i}]")]
    return np.array(flat(value, list(shape), where), dtype=float).reshape(shape)


def reference_robot():
    """RTB's DH Panda, ending at the flange; fails if it is not Franka's table."""
    robot = rtb.models.DH.Panda()
    problems = []
    if robot.n != 7 or not all(link.mdh and link.isrevolute for link in robot.links):
        problems.append("not 7 revolute modified-DH links")
    for i, link in enumerate(robot.links):
        d_expected = FRANKA_D[i] + (FRANKA_FLANGE_D if i == 6 else 0.0)
        got = (link.a, link.d, link.alpha, link.offset, *link.qlim)
        want = (FRANKA_A[i], d_expected, FRANKA_ALPHA[i], 0.0, *FRANKA_QLIM[i])
        if max(abs(g - w) for g, w in zip(got, want)) > TOL_MODEL:
            problems.append(f"joint {i + 1}: (a, d, alpha, offset, qmin, qmax) = {got}, Franka {want}")
    if abs(robot.base.A - np.eye(4)).max() > TOL_MODEL:
        problems.append(f"base is not the identity: {robot.base.A.tolist()}")
    hand = SE3.Tz(0.103) * SE3.Rz(-math.pi / 4)
    if abs(robot.tool.A - hand.A).max() > TOL_MODEL:
        problems.append(f"tool is not the hand Tz(0.103)·Rz(-45°): {robot.tool.A.tolist()}")
    robot.tool = SE3()  # link 7 already carries the flange: the end frame is the flange
    zero = robot.fkine(np.zeros(7)).A
    flange_at_zero = np.array([[1, 0, 0, 0.088], [0, -1, 0, 0], [0, 0, -1, 0.926], [0, 0, 0, 1]])
    if abs(zero - flange_at_zero).max() > TOL_MODEL:
        problems.append(f"end frame at q = 0 is not the flange: {zero.tolist()}")
    if problems:
        sys.exit("validate_chain_rtb: the reference model is not Franka's Panda ending at the flange:\n  "
                 + "\n  ".join(problems))
    return robot


def clock(hour):
    a = math.radians(30.0 * hour)
    return np.array([math.cos(a), -math.sin(a), 0.0])


def expected_directions():
    out = {}
    for i, v in enumerate(DIRECTIONS):
        v = np.array(v)
        out[f"v{i}"] = v / np.linalg.norm(v)
    for h in HOURS:
        out[f"h{h}"] = clock(h)
    return out


class Checks:
    def __init__(self):
        self.worst = {}
        self.failures = []
        self.count = 0
        self.axes_skipped = 0
        self.kind = {}

    def record(self, quantity, error, tol, where, detail="", kind="abs"):
        self.count += 1
        self.kind[quantity] = kind
        if quantity not in self.worst or not error <= self.worst[quantity]:
            self.worst[quantity] = error  # NaN sticks, so it is reported
        if not error <= tol:
            self.failures.append(f"{where}: {quantity} off by {error:.3g} (tolerance {tol:g}){detail}")

    def absolute(self, quantity, got, want, tol, where):
        err = float(np.max(np.abs(np.asarray(got) - np.asarray(want))))
        self.record(quantity, err, tol, where, f"\n      got  {np.asarray(got).tolist()}\n      want {np.asarray(want).tolist()}")

    def relative(self, quantity, got, want, tol, where):
        got, want = float(got), float(want)
        err = abs(got - want) / abs(want) if want != 0 else abs(got - want)
        self.record(quantity, err, tol, where, f": got {got!r}, want {want!r}", kind="rel")


def check_configuration(checks, k, q_sent, cfg, robot, urdf, directions):
    where = f"configurations[{k}]"
    q_got = need(cfg, "q", where)
    if not (isinstance(q_got, list) and len(q_got) == 7
            and all(type(x) in (int, float) and float(x) == s for x, s in zip(q_got, q_sent))):
        checks.failures.append(f"{where}: q echoed as {q_got!r}, sent {list(q_sent)!r}")
    q = np.array(q_sent)

    T = robot.fkine(q).A
    J = robot.jacob0(q)[:3, :]
    # the reference's own consistency: RTB's URDF Panda, its flange link
    Tu = urdf.fkine(q, end="panda_link8").A
    Ju = urdf.jacob0(q, end="panda_link8")[:3, :]
    model_err = max(abs(Tu - T).max(), abs(Ju - J).max())
    if model_err > TOL_MODEL:
        sys.exit(f"validate_chain_rtb: RTB's DH and URDF Panda disagree by {model_err:.3g} at q = {q.tolist()}")

    checks.absolute("position", array(need(cfg, "position", where), (3,), f"{where}.position"),
                    T[:3, 3], TOL_ABS, where)
    checks.absolute("rotation", array(need(cfg, "rotation", where), (3, 3), f"{where}.rotation"),
                    T[:3, :3], TOL_ABS, where)
    checks.absolute("jacobian", array(need(cfg, "jacobian", where), (3, 7), f"{where}.jacobian"),
                    J, TOL_ABS, where)
    w_ref = float(robot.manipulability(q, method="yoshikawa", axes="trans"))
    checks.relative("yoshikawa", number(need(cfg, "yoshikawa", where), f"{where}.yoshikawa"),
                    w_ref, TOL_REL, where)

    A = J @ J.T
    lam, vec = np.linalg.eigh(A)
    lam, vec = lam[::-1], vec[:, ::-1]          # descending
    radii = np.sqrt(np.maximum(lam, 0.0))
    radii_got = array(need(cfg, "radii", where), (3,), f"{where}.radii")
    for i in range(3):
        checks.relative("radii", radii_got[i], radii[i], TOL_REL, f"{where}.radii[{i}]")
    axes_got = array(need(cfg, "axes", where), (3, 3), f"{where}.axes")
    for i in range(3):
        gap = min(abs(lam[i] - lam[j]) for j in range(3) if j != i) / lam[0]
        if gap < GAP_AXIS:
            checks.axes_skipped += 1
            continue
        err = min(np.abs(axes_got[i] - vec[:, i]).max(), np.abs(axes_got[i] + vec[:, i]).max())
        checks.record("axes", float(err), TOL_AXIS, f"{where}.axes[{i}]",
                      f"\n      got  {axes_got[i].tolist()}\n      want ±{vec[:, i].tolist()}")

    listed = need(cfg, "directions", where)
    if not isinstance(listed, list):
        raise Invalid(f"{where}.directions is not an array")
    by_label = {}
    for j, d in enumerate(listed):
        label = need(d, "label", f"{where}.directions[{j}]")
        if label in by_label:
            checks.failures.append(f"{where}: direction {label!r} listed twice")
        by_label[label] = (j, d)
    if sorted(map(str, by_label)) != sorted(directions):
        checks.failures.append(f"{where}: direction labels {sorted(map(str, by_label))}, expected {sorted(directions)}")
    for label, nu in directions.items():
        if label not in by_label:
            continue
        j, d = by_label[label]
        at = f"{where}.directions[{j}] ({label})"
        checks.absolute("vector", array(need(d, "vector", at), (3,), f"{at}.vector"), nu, TOL_VECTOR, at)
        c = vec.T @ nu
        r = 1.0 / math.sqrt(float(np.sum(c * c / lam)))
        ell = math.sqrt(float(nu @ A @ nu))
        for key, want in (("r", r), ("l", ell), ("delta_r", DISPLACEMENT / r), ("delta_l", DISPLACEMENT / ell)):
            value = need(d, key, at)
            if value is None:
                checks.failures.append(f"{at}: {key} is null, want {want!r}")
                continue
            checks.relative(key, number(value, f"{at}.{key}"), want, TOL_REL, f"{at}.{key}")


def strict_json(text):
    def bad(token):
        raise ValueError(f"non-finite number {token} in the JSON")
    return json.loads(text, parse_constant=bad)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("binary")
    parser.add_argument("chain")
    parser.add_argument("--count", type=int, default=200)
    parser.add_argument("--seed", type=int, default=20240607)
    args = parser.parse_args()
    if args.count < 100:
        parser.error("--count must be at least 100")

    robot = reference_robot()
    urdf = rtb.models.Panda()
    directions = expected_directions()

    lo, hi = np.array(FRANKA_QLIM).T
    qs = np.random.default_rng(args.seed).uniform(lo, hi, size=(args.count, 7))
    sent = [[float(x) for x in q] for q in qs]

    with tempfile.TemporaryDirectory() as tmp:
        qfile = os.path.join(tmp, "q.json")
        with open(qfile, "w") as f:
            json.dump(sent, f)
        cmd = [args.binary, "simulate", "chain", args.chain, "--q-file", qfile]
        for v in DIRECTIONS:
            cmd += ["--direction", ",".join(f"{x:g}" for x in v)]
        cmd += ["--hours", ",".join(str(h) for h in HOURS), "--json"]
        try:
            run = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        except (OSError, subprocess.TimeoutExpired) as e:
            print(f"validate_chain_rtb: could not run {' '.join(cmd)}: {e}", file=sys.stderr)
            return 2
    if run.returncode != 0:
        print(f"validate_chain_rtb: `{' '.join(cmd)}` exited with {run.returncode}; its stderr:\n"
              f"{run.stderr[-4000:]}", file=sys.stderr)
        return 2
    try:
        out = strict_json(run.stdout)
    except ValueError as e:
        print(f"validate_chain_rtb: stdout is not one strict JSON document ({e}); it begins:\n"
              f"{run.stdout[:2000]}", file=sys.stderr)
        return 2

    checks = Checks()
    try:
        chain = need(out, "chain", "the output")
        name = need(chain, "name", "chain")
        dof = need(chain, "dof", "chain")
        joints = need(chain, "joints", "chain")
        end = need(chain, "end", "chain")
        if not (isinstance(name, str) and isinstance(end, str)):
            checks.failures.append(f"chain name {name!r} and end {end!r} must be strings")
        if dof != 7 or not (isinstance(joints, list) and len(joints) == 7
                            and all(isinstance(j, str) for j in joints)):
            checks.failures.append(f"chain dof {dof!r}, joints {joints!r}: expected 7 named joints")
        weighting = need(out, "weighting", "the output")
        if weighting != "velocity":
            checks.failures.append(f"weighting is {weighting!r}, expected 'velocity'")
        checks.relative("displacement_m", number(need(out, "displacement_m", "the output"), "displacement_m"),
                        DISPLACEMENT, TOL_REL, "the output")
        configs = need(out, "configurations", "the output")
        if not isinstance(configs, list) or len(configs) != len(sent):
            n = len(configs) if isinstance(configs, list) else configs
            print(f"validate_chain_rtb: {n} configurations in the output, {len(sent)} sent", file=sys.stderr)
            return 1
        for k, (q, cfg) in enumerate(zip(sent, configs)):
            check_configuration(checks, k, q, cfg, robot, urdf, directions)
    except Invalid as e:
        print(f"validate_chain_rtb: malformed output: {e}", file=sys.stderr)
        return 1

    worst = "; ".join(kind + " " + ", ".join(f"{k} {v:.2g}" for k, v in checks.worst.items()
                                             if checks.kind[k] == kind) for kind in ("abs", "rel"))
    version = importlib.metadata.version("roboticstoolbox-python")
    if checks.failures:
        shown = "\n  ".join(checks.failures[:20])
        more = f"\n  … and {len(checks.failures) - 20} more" if len(checks.failures) > 20 else ""
        print(f"validate_chain_rtb: {len(checks.failures)} mismatches against RTB {version} "
              f"over {len(sent)} configurations:\n  {shown}{more}\n(worst: {worst})", file=sys.stderr)
        return 1
    print(f"chain-rtb: {len(sent)} Panda configurations × {len(directions)} directions agree with "
          f"roboticstoolbox-python {version} ({checks.count} values; worst: {worst}; "
          f"{checks.axes_skipped} near-degenerate axes not compared)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
