#!/usr/bin/env python3
"""Derive the closed-form Lagrangian dynamics of the wmra arm and emit Rust.

    python3 tools/derive_dynamics.py            # (re)write crates/model/src/dynamics_generated.rs
    python3 tools/derive_dynamics.py --check    # exit 1 if the checked-in file is stale

Coordinates Theta = [theta1, theta2, theta3, y_b] (see crates/model/src/model.rs). Frames follow
Table 1 of the paper in Craig's modified DH convention:

    0 -> B : translation y_b along y0 (the carriage never rotates)
    B -> 1 : Dz(d1) Rz(theta1)
    1 -> 2 : Rx(+90 deg) Rz(theta2)
    2 -> 3 : Dx(a2) Rz(theta3)
    3 -> 4 : Dx(a3)                (tool point; a payload there is lumped into body 3)

Each moving body b is described by its lumped inertial parameters about its own frame origin,
in its own axes: mass m, first moment h = m c (3) and second moment J (6 unique), see
`Lumped` in model.rs. The carriage only translates, so only its mass enters.

Kinetic energy of body b, with v the velocity of the frame origin and w the angular velocity,
both in body axes:

    K_b = 1/2 m v.v + v.(w x h) + 1/2 w^T J w

Potential energy, gravity g in frame 0, p the frame origin and R the body orientation:

    U = - sum_b g^T (m p + R h)

evaluated on gravity in frame-1 axes, g1 = R01^T g (symbols g1x, g1y; dg1x/dq1 = g1y,
dg1y/dq1 = -g1x), which keeps G compact; the script checks it equals the frame-0 form.

Then M = d^2 K / d qd^2, C from the Christoffel symbols of M, V = C qd, G = dU/dq and
tau = M qdd + V + G. Everything is built directly on the symbols s1 c1 s2 c2 s3 c3 s23 c23
(sin/cos of q1, q2, q3 and q2 + q3); derivatives with respect to q use the chain rule on those
symbols, so no trigonometric simplification is needed. Products of s_i^2 are reduced with
s_i^2 = 1 - c_i^2 (a polynomial normal form), and sympy's `cse` shares subexpressions.
"""

from __future__ import annotations

import argparse
import difflib
import pathlib
import sys

import sympy as sp

ROOT = pathlib.Path(__file__).resolve().parent.parent
OUT = ROOT / "crates" / "model" / "src" / "dynamics_generated.rs"
COMMAND = "python3 tools/derive_dynamics.py"

# ---------------------------------------------------------------------------------------------
# Symbols. Names are chosen so that they print directly as Rust field accesses.

TRIG_NAMES = ["s1", "c1", "s2", "c2", "s3", "c3", "s23", "c23"]
TRIG = {n: sp.Symbol(f"t.{n}", real=True) for n in TRIG_NAMES}
s1, c1, s2, c2, s3, c3, s23, c23 = (TRIG[n] for n in TRIG_NAMES)
YB = sp.Symbol("t.yb", real=True)  # y_b enters only the potential energy
# Gravity in frame-1 axes: g1 = R01^T g = (c1 gx + s1 gy, c1 gy - s1 gx, gz). Writing U on it keeps
# G compact; the generated code defines g1x, g1y where used (see BINDINGS).
G1X, G1Y = sp.Symbol("g1x", real=True), sp.Symbol("g1y", real=True)

QD = [sp.Symbol(f"qd[{i}]", real=True) for i in range(4)]
QDD = [sp.Symbol(f"qdd[{i}]", real=True) for i in range(4)]

# Parameters, read straight off `&Model`: geometry, gravity (frame 0) and the lumped bodies
# `[carriage, turntable, upper arm, forearm + payload]` (m, h = m c, j about the frame origin).
GEOM_NAMES = ["d1", "a2", "a3"]
GRAV_NAMES = ["gx", "gy", "gz"]
P = {n: sp.Symbol(f"geo.{n}", real=True) for n in GEOM_NAMES}
P.update({n: sp.Symbol(f"grav.{n[1]}", real=True) for n in GRAV_NAMES})
P["m0"] = sp.Symbol("b[0].m", real=True)
for b in (1, 2, 3):
    P[f"m{b}"] = sp.Symbol(f"b[{b}].m", real=True)
    for ax in "xyz":
        P[f"h{b}{ax}"] = sp.Symbol(f"b[{b}].h.{ax}", real=True)
    for name, field in [("xx", "m11"), ("yy", "m22"), ("zz", "m33"), ("xy", "m12"), ("xz", "m13"), ("yz", "m23")]:
        P[f"j{b}{name}"] = sp.Symbol(f"b[{b}].j.{field}", real=True)
BINDINGS = [
    ("geo.", "let geo = model.geometry();"),
    ("grav.", "let grav = model.gravity();"),
    ("g1", "let grav = model.gravity();"),
    ("b[", "let b = model.lumped();"),
    ("g1", "let g1x = t.c1*grav.x + t.s1*grav.y;"),
    ("g1", "let g1y = t.c1*grav.y - t.s1*grav.x;"),
]

# Derivatives of the trig symbols with respect to q1, q2, q3 (y_b: none).
DTRIG = [
    {s1: c1, c1: -s1, G1X: G1Y, G1Y: -G1X},
    {s2: c2, c2: -s2, s23: c23, c23: -s23},
    {s3: c3, c3: -s3, s23: c23, c23: -s23},
]


def dq(expr: sp.Expr, k: int) -> sp.Expr:
    """Partial derivative with respect to q_k (0-based, Theta order) by the chain rule."""
    if k == 3:
        return sp.diff(expr, YB)
    return sp.Add(*[sp.diff(expr, sym) * d for sym, d in DTRIG[k].items()])


def rz(s: sp.Expr, c: sp.Expr) -> sp.Matrix:
    return sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])


RX90 = sp.Matrix([[1, 0, 0], [0, 0, -1], [0, 1, 0]])


def body(b: int):
    m = P[f"m{b}"]
    h = sp.Matrix([P[f"h{b}x"], P[f"h{b}y"], P[f"h{b}z"]])
    jxx, jyy, jzz = P[f"j{b}xx"], P[f"j{b}yy"], P[f"j{b}zz"]
    jxy, jxz, jyz = P[f"j{b}xy"], P[f"j{b}xz"], P[f"j{b}yz"]
    j = sp.Matrix([[jxx, jxy, jxz], [jxy, jyy, jyz], [jxz, jyz, jzz]])
    return m, h, j


def pythagoras(expr: sp.Expr) -> sp.Expr:
    """Normal form of a polynomial in the trig symbols modulo s^2 + c^2 = 1 (s^2 -> 1 - c^2)."""
    expr = sp.expand(expr)
    gens = [s1, c1, s2, c2, s3, c3, s23, c23]
    ideal = [s1**2 + c1**2 - 1, s2**2 + c2**2 - 1, s3**2 + c3**2 - 1, s23**2 + c23**2 - 1]
    _, r = sp.reduced(expr, ideal, *gens, order="lex")
    return sp.expand(r)


def collect_qd(expr: sp.Expr) -> sp.Expr:
    """Group a polynomial in qd by the monomials qd_i qd_j (or qd_i), and each coefficient by the
    trig symbols: about half the operations of the expanded form."""
    monomials = [QD[i] * QD[j] for i in range(4) for j in range(i, 4)] + QD
    groups = sp.collect(sp.expand(expr), monomials, evaluate=False)
    trig = list(TRIG.values())
    return sp.Add(*[mono * sp.collect(coef, trig) for mono, coef in groups.items()])


def derive():
    d1, a2 = P["d1"], P["a2"]
    qd1, qd2, qd3, ybd = QD

    # Orientations in frame 0 (frame 3 uses q2 + q3 directly).
    r01 = rz(s1, c1)
    r02 = r01 * RX90 * rz(s2, c2)
    r03 = r01 * RX90 * rz(s23, c23)
    r23 = rz(s3, c3)

    # Carriage velocity in frame 0 (= frame B axes): the track runs along y0.
    v_b = sp.Matrix([0, ybd, 0])
    z0 = sp.Matrix([0, 0, 1])

    # Body 1 (turntable): origin d1 above B, rotates about z0.
    w1 = sp.Matrix([0, 0, qd1])
    v1 = r01.T * v_b
    # Body 2 (upper arm): same origin as frame 1.
    w2 = r02.T * (qd1 * z0) + sp.Matrix([0, 0, qd2])
    v2 = r02.T * v_b
    # Body 3 (forearm + payload): origin a2 along x2; z3 = z2, so w3 = R03^T qd1 z0 + (qd2+qd3) z.
    w3 = r03.T * (qd1 * z0) + sp.Matrix([0, 0, qd2 + qd3])
    v3 = r03.T * v_b + r23.T * w2.cross(sp.Matrix([a2, 0, 0]))

    kin = sp.Rational(1, 2) * P["m0"] * ybd**2
    for b, (v, w) in zip((1, 2, 3), ((v1, w1), (v2, w2), (v3, w3))):
        m, h, j = body(b)
        kin += (
            sp.Rational(1, 2) * m * v.dot(v)
            + v.dot(w.cross(h))
            + sp.Rational(1, 2) * (w.T * j * w)[0, 0]
        )

    # Potential energy on gravity in frame-1 axes: g^T (m p + R h) with p = (0, y_b, 0) + R01 p1
    # and R = R01 R1 gives g^T (0, y_b, 0) m + g1^T (m p1 + R1 h), p1 and R1 relative to frame 1.
    g1 = sp.Matrix([G1X, G1Y, P["gz"]])
    r12 = RX90 * rz(s2, c2)
    r13 = RX90 * rz(s23, c23)
    o1 = sp.Matrix([0, 0, d1])
    o3 = o1 + r12 * sp.Matrix([a2, 0, 0])
    mass = P["m0"] + P["m1"] + P["m2"] + P["m3"]
    first_moment = sp.zeros(3, 1)
    for b, (o, r) in zip((1, 2, 3), ((o1, sp.eye(3)), (o1, r12), (o3, r13))):
        m, h, _ = body(b)
        first_moment += m * o + r * h
    first_moment = first_moment.applyfunc(lambda e: sp.collect(sp.expand(e), [s2, c2, s23, c23]))
    pot = -(P["gy"] * YB * mass) - g1.dot(first_moment)

    # Sanity: the same as U = -sum g^T (m p + R h) written in frame 0.
    g0 = sp.Matrix([P["gx"], P["gy"], P["gz"]])
    p_b = sp.Matrix([0, YB, 0])
    direct = -P["m0"] * g0.dot(p_b)
    for b, (o, r) in zip((1, 2, 3), ((o1, r01), (o1, r02), (o3, r03))):
        m, h, _ = body(b)
        direct += -g0.dot(m * (p_b + r01 * o) + r * h)
    g1_of_q = {G1X: c1 * P["gx"] + s1 * P["gy"], G1Y: c1 * P["gy"] - s1 * P["gx"]}
    assert sp.expand(pot.subs(g1_of_q) - direct) == 0, "potential in frame-1 axes is wrong"

    # Mass matrix: Hessian of K in qd; 10 unique entries, upper triangle row by row.
    mm = [[None] * 4 for _ in range(4)]
    for i in range(4):
        for jj in range(i, 4):
            e = pythagoras(sp.diff(kin, QD[i], QD[jj]))
            mm[i][jj] = e
            mm[jj][i] = e

    # Christoffel symbols of the first kind: C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) qd_i.
    dm = [[[dq(mm[i][jj], k) for k in range(4)] for jj in range(4)] for i in range(4)]
    cor = [[None] * 4 for _ in range(4)]
    for k in range(4):
        for jj in range(4):
            e = 0
            for i in range(4):
                e += sp.Rational(1, 2) * (dm[k][jj][i] + dm[k][i][jj] - dm[i][jj][k]) * QD[i]
            cor[k][jj] = collect_qd(pythagoras(e))
    # V = C qd, written directly: V_k = sum_ij (dM_kj/dq_i - 1/2 dM_ij/dq_k) qd_i qd_j.
    vel = []
    for k in range(4):
        e = 0
        for i in range(4):
            for jj in range(4):
                e += (dm[k][jj][i] - sp.Rational(1, 2) * dm[i][jj][k]) * QD[i] * QD[jj]
        vel.append(collect_qd(pythagoras(e)))

    grav = [dq(pot, k) for k in range(4)]

    # Sanity: V equals C qd symbolically, and the track coordinate is cyclic in M.
    for k in range(4):
        diff = sp.expand(vel[k] - sum(cor[k][jj] * QD[jj] for jj in range(4)))
        assert diff == 0, f"V != C qd in row {k}"
    for i in range(4):
        for jj in range(4):
            assert sp.diff(mm[i][jj], YB) == 0

    return mm, cor, vel, grav, pot


# ---------------------------------------------------------------------------------------------
# Rust printer (f64 literals, x*x for squares, explicit parentheses).


def lit(v: sp.Rational) -> str:
    f = float(v)
    if sp.Rational(f) != v:
        return f"({float(v.p)!r}/{float(v.q)!r})"
    s = repr(f)
    if "e" not in s and "." not in s:
        s += ".0"
    return s


def pr(e: sp.Expr, parent: int = 0) -> str:
    """Print `e`; `parent` is the precedence of the enclosing operator (0 none, 1 add, 2 mul)."""
    if e.is_Symbol:
        return e.name
    if e.is_Rational:
        s = lit(e)
        return f"({s})" if (s.startswith("-") and parent > 0) else s
    if e.is_Add:
        terms = sorted(e.args, key=sp.default_sort_key)
        out = pr(terms[0], 1)
        for t in terms[1:]:
            c, rest = t.as_coeff_Mul()
            if c.is_Rational and c < 0:
                out += " - " + pr(-t, 2)
            else:
                out += " + " + pr(t, 1)
        return f"({out})" if parent >= 2 else out
    if e.is_Mul:
        c, rest = e.as_coeff_Mul()
        if c.is_Rational and c < 0:
            s = "-" + pr(-e, 2)
            return f"({s})" if parent > 0 else s
        num, den = [], []
        for f in sorted(sp.Mul.make_args(e), key=sp.default_sort_key):
            if f.is_Pow and f.exp.is_Integer and f.exp < 0:
                den.append(f.base**-f.exp)
            else:
                num.append(f)
        s = "*".join(pr(f, 2) for f in num) if num else "1.0"
        for f in den:
            s += "/" + pr(f, 3)
        return f"({s})" if parent >= 3 else s
    if e.is_Pow and e.exp.is_Integer:
        n = int(e.exp)
        if n < 0:
            return f"(1.0/{pr(e.base**-n, 3)})"
        if n == 2:
            b = pr(e.base, 3)
            return f"{b}*{b}" if parent < 3 else f"({b}*{b})"
        return f"{pr(e.base, 3)}.powi({n})"
    raise ValueError(f"cannot print {e!r} ({type(e)})")


def emit_fn(
    name: str, doc: str, args: str, outputs: list[tuple[str, sp.Expr]], ret=None
) -> tuple[str, int]:
    """One Rust function computing `outputs` (target, expression) after `cse`; returns its text
    and its operation count."""
    exprs = [e for _, e in outputs]
    subs, red = sp.cse(exprs, symbols=sp.numbered_symbols("x"), optimizations="basic")
    lines = []
    for line in doc.strip().splitlines():
        lines.append(f"/// {line}".rstrip())
    lines.append("#[rustfmt::skip]")
    lines.append("#[inline(always)]")
    sig = f"pub(crate) fn {name}({args})"
    if ret:
        sig += f" -> {ret}"
    lines.append(sig + " {")
    used = {sym.name for e in exprs for sym in e.free_symbols}
    emitted = []
    for prefix, binding in BINDINGS:
        if any(u.startswith(prefix) for u in used) and binding not in emitted:
            emitted.append(binding)
            lines.append(f"    {binding}")
    for sym, e in subs:
        lines.append(f"    let {sym.name} = {pr(e)};")
    for (target, _), e in zip(outputs, red):
        if target == "return":
            lines.append(f"    {pr(e)}")
        else:
            lines.append(f"    {target} = {pr(e)};")
    lines.append("}")
    nops = sum(sp.count_ops(e) for _, e in subs) + sum(sp.count_ops(e) for e in red)
    return "\n".join(lines) + "\n", nops


UPPER = [(i, j) for i in range(4) for j in range(i, 4)]


def generate() -> tuple[str, dict[str, int]]:
    """The whole generated file and the operation count of each function."""
    mm, cor, vel, grav, pot = derive()
    out = []
    out.append(
        f"""//! Closed-form dynamics of the wmra arm. GENERATED FILE, DO NOT EDIT.
//!
//! Generated by `{COMMAND}` (sympy {sp.__version__}) from the Lagrangian of
//! `docs/dynamics.md`; check it is current with `{COMMAND} --check`.
//! The public, documented API is `crate::dynamics`.
//!
//! The parameters are read straight off the model: `geo` its geometry, `grav` gravity in
//! frame 0, `b` the lumped bodies `[carriage, turntable, upper arm, forearm + payload]`
//! (mass `m`, first moment `h`, inertia `j` about the frame origin, body axes).
//! Mass matrix entries are stored as the upper triangle, row by row:
//! `[m00, m01, m02, m03, m11, m12, m13, m22, m23, m33]`.

use crate::model::Model;

/// Sines and cosines of q1, q2, q3 and q2 + q3, and the track coordinate y_b.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Trig {{
"""
    )
    for n in TRIG_NAMES + ["yb"]:
        out.append(f"    pub {n}: f64,\n")
    out.append("}\n")

    stats = {}
    m_out = [(f"mm[{k}]", mm[i][j]) for k, (i, j) in enumerate(UPPER)]
    v_out = [(f"v[{k}]", vel[k]) for k in range(4)]
    g_out = [(f"g[{k}]", grav[k]) for k in range(4)]
    c_out = [(f"c[{4 * i + j}]", cor[i][j]) for i in range(4) for j in range(4)]
    tau = []
    for k in range(4):
        e = vel[k] + grav[k] + sum(mm[k][j] * QDD[j] for j in range(4))
        tau.append((f"tau[{k}]", e))

    fns = [
        (
            "mass_matrix",
            "Mass matrix M(q), upper triangle row by row.",
            "model: &Model, t: &Trig, mm: &mut [f64; 10]",
            m_out,
            None,
        ),
        (
            "velocity_terms",
            "Velocity terms V(q, qd) = C(q, qd) qd.",
            "model: &Model, t: &Trig, qd: &[f64; 4], v: &mut [f64; 4]",
            v_out,
            None,
        ),
        (
            "coriolis_matrix",
            "Coriolis matrix C(q, qd) from the Christoffel symbols of M, row-major.",
            "model: &Model, t: &Trig, qd: &[f64; 4], c: &mut [f64; 16]",
            c_out,
            None,
        ),
        (
            "gravity_terms",
            "Gravity terms G(q) = dU/dq.",
            "model: &Model, t: &Trig, g: &mut [f64; 4]",
            g_out,
            None,
        ),
        (
            "terms",
            "M(q), V(q, qd) and G(q) together, sharing subexpressions.",
            "model: &Model, t: &Trig, qd: &[f64; 4], mm: &mut [f64; 10], v: &mut [f64; 4], g: &mut [f64; 4]",
            m_out + v_out + g_out,
            None,
        ),
        (
            "inverse_dynamics",
            "Inverse dynamics tau = M(q) qdd + V(q, qd) + G(q), fused.",
            "model: &Model, t: &Trig, qd: &[f64; 4], qdd: &[f64; 4], tau: &mut [f64; 4]",
            tau,
            None,
        ),
        (
            "potential_energy",
            "Potential energy U(q) = -sum g^T (m p + R h) over the moving bodies (the carriage's\n"
            "own centre-of-mass offset is a constant the caller adds).",
            "model: &Model, t: &Trig",
            [("return", pot)],
            "f64",
        ),
    ]
    for name, doc, args, outputs, ret in fns:
        text, nops = emit_fn(name, doc, args, outputs, ret)
        stats[name] = nops
        out.append("\n" + text)
    return "".join(out), stats


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="fail if the checked-in file is stale")
    ap.add_argument("--stats", action="store_true", help="print operation counts per function")
    args = ap.parse_args()
    text, stats = generate()
    if args.stats:
        for k, v in stats.items():
            print(f"{k}: {v} ops", file=sys.stderr)
    if args.check:
        current = OUT.read_text() if OUT.exists() else ""
        if current != text:
            diff = difflib.unified_diff(
                current.splitlines(), text.splitlines(), "checked-in", "regenerated", lineterm=""
            )
            print("\n".join(list(diff)[:60]), file=sys.stderr)
            print(f"{OUT} is stale: run `{COMMAND}`", file=sys.stderr)
            return 1
        print(f"{OUT.relative_to(ROOT)} is up to date")
        return 0
    OUT.write_text(text)
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
