"""Symbolic derivation of the Feedback Linearisation law (survey §4.3, eqs. 27 and 36–41).

This script is the source of ``guidance/followers/fl_lie.py``: it builds the extended system of
eqs. (27) + (37) with sympy, takes the Lie derivatives of the outputs of eq. (36) along the drift f
and the input fields g, checks the vector relative degree {4, 4, 4, 2}, and writes the results as
plain-float Python (common subexpressions named, no sympy or numpy at run time).

Regenerate after changing anything here (sympy is a dev dependency)::

    python -m guidance.followers.fl_derive            # rewrite fl_lie.py
    python -m guidance.followers.fl_derive --check    # exit 1 if fl_lie.py is out of date

The extended system (14 states, world-frame velocities as in eqs. 25–26)::

    x_e = (x, y, z, uʷ, vʷ, wʷ, p, q, r, φ, θ, ψ, ζ1, ζ2),   u = (u1, τφ, τθ, τψ)
    ẋ_e = f(x_e) + g(x_e) u

with T = ζ1, ζ̇1 = ζ2, ζ̇2 = u1 (eq. 37), so the thrust column of eq. (27) moves into the drift:
    ẋ, ẏ, ż       = uʷ, vʷ, wʷ                               (eq. 26)
    u̇ʷ, v̇ʷ, ẇʷ    = R1 ζ1, R2 ζ1, R3 ζ1 − g                  (eqs. 25, 31–33)
    ṗ, q̇, ṙ       = J1 q r + Cx τφ, J2 p r + Cy τθ, J3 p q + Cz τψ   (eqs. 28–30, 35; no gyroscopic term)
    φ̇             = p + tan θ R4                             (eq. 34: R4 = q sin φ + r cos φ)
    θ̇             = q cos φ − r sin φ   (eq. 4; the paper prints "+ r sin φ": errata 8, variant "printed")
    ψ̇             = R4 / cos θ
    ζ̇1, ζ̇2        = ζ2, u1

(eq. 27 lists the rows as ψ̇, θ̇, φ̇ but their right-hand sides are those of φ̇, θ̇, ψ̇ above.)

Outputs (eq. 36 with f_z of eq. 46 generalised to a helix of climb c per radian and start height z0):
    h1 = x² + y² − A²,   h2 = z − c·atan2(y, x) − z0,   h3 = A·atan2(y, x),   h4 = ψ
The generated code takes the *unwrapped* angle ``ang`` (errata 10) for the values of h2 and h3; the
angle's derivatives do not depend on the lap, so every higher Lie derivative uses atan2's gradient.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import sympy as sp
from sympy.printing.precedence import PRECEDENCE
from sympy.printing.pycode import PythonCodePrinter

OUTPUT = Path(__file__).with_name("fl_lie.py")

STATE_NAMES = ("x", "y", "z", "uw", "vw", "ww", "p", "q", "r", "phi", "theta", "psi", "zeta1", "zeta2")
PARAM_NAMES = ("m", "g", "jxx", "jyy", "jzz", "a", "climb", "z0")
TRIG = ("phi", "theta", "psi")


def extended_system(theta_dot_row: str):
    """(states, params, f, G) of the extended system; ``theta_dot_row`` is "consistent" or "printed"."""
    xs = sp.symbols(STATE_NAMES, real=True)
    ps = sp.symbols(PARAM_NAMES, positive=True)
    x, y, z, uw, vw, ww, p, q, r, phi, theta, psi, zeta1, zeta2 = xs
    m, g, jxx, jyy, jzz, _a, _climb, _z0 = ps
    s_f, c_f = sp.sin(phi), sp.cos(phi)
    s_t, c_t = sp.sin(theta), sp.cos(theta)
    s_s, c_s = sp.sin(psi), sp.cos(psi)
    r1 = (s_f * s_s + c_f * s_t * c_s) / m  # eq. (31)
    r2 = (-s_f * c_s + c_f * s_t * s_s) / m  # eq. (32)
    r3 = c_f * c_t / m  # eq. (33)
    r4 = s_f * q + c_f * r  # eq. (34)
    j1 = (jyy - jzz) / jxx  # eq. (28)
    j2 = (jzz - jxx) / jyy  # eq. (29)
    j3 = (jxx - jyy) / jzz  # eq. (30)
    if theta_dot_row == "consistent":
        theta_dot = q * c_f - r * s_f  # eq. (4), ZYX kinematics (errata 8)
    elif theta_dot_row == "printed":
        theta_dot = q * c_f + r * s_f  # eq. (27) as printed
    else:
        raise ValueError(theta_dot_row)
    f = sp.Matrix([
        uw, vw, ww,  # eq. (26)
        r1 * zeta1, r2 * zeta1, r3 * zeta1 - g,  # eq. (25) with T = ζ1 (eq. 37)
        q * r * j1, p * r * j2, p * q * j3,  # eq. (27)
        p + s_t / c_t * r4, theta_dot, r4 / c_t,  # eq. (27) Euler rows
        zeta2, 0,  # eq. (37)
    ])
    G = sp.zeros(14, 4)
    G[13, 0] = 1  # ζ̇2 = u1
    G[6, 1] = 1 / jxx  # C_x, eq. (35)
    G[7, 2] = 1 / jyy  # C_y
    G[8, 3] = 1 / jzz  # C_z
    return xs, ps, f, G


def lie(h, field, xs):
    """L_field h = ∇h · field, summing only over the states h depends on."""
    free = h.free_symbols
    return sp.Add(*[sp.diff(h, s) * field[i] for i, s in enumerate(xs) if s in free and field[i] != 0])


def derive(theta_dot_row: str):
    """The linear states (eq. 38), α (eq. 40), β (eq. 41) as sympy expressions, plus the symbols."""
    xs, ps, f, G = extended_system(theta_dot_row)
    x, y, z = xs[:3]
    psi = xs[11]
    _m, _g, _jxx, _jyy, _jzz, a, climb, z0 = ps
    ang = sp.Symbol("ang", real=True)  # the unwrapped atan2(y, x), used for the values only
    theta_xy = sp.atan2(y, x)
    outputs = [x**2 + y**2 - a**2, z - climb * theta_xy - z0, a * theta_xy, psi]  # eq. (36), (46)
    degrees = (4, 4, 4, 2)
    states, alpha, beta = [], [], []
    for h, rho in zip(outputs, degrees):
        chain = [h]
        for k in range(rho):
            chain.append(sp.expand(lie(chain[-1], f, xs)) if k < 2 else lie(chain[-1], f, xs))
        # relative degree: L_g L_f^k h = 0 for k < ρ − 1 (checked exactly: these are structural zeros)
        for k in range(rho - 1):
            for j in range(4):
                if sp.simplify(lie(chain[k], G[:, j], xs)) != 0:
                    raise AssertionError(f"relative degree below {rho}: L_g{j + 1} L_f^{k} h ≠ 0")
        # simplify what is cheap to simplify (seconds); L_f^3 h2 alone would take a minute, and cse
        # does as well on the rest.  β simplifies to short exact forms, its structural zeros included.
        low = [sp.simplify(e) if k <= 2 else e for k, e in enumerate(chain[:rho])]
        states.append([low[0].subs(theta_xy, ang)] + low[1:])
        alpha.append(chain[rho])  # eq. (40)
        beta.append([sp.simplify(lie(chain[rho - 1], G[:, j], xs)) for j in range(4)])  # eq. (41)
    for expr in [e for row in states for e in row[1:]] + alpha + [b for row in beta for b in row]:
        if expr.has(sp.atan2):
            raise AssertionError("a Lie derivative still depends on the lap (atan2)")
    return xs, ps, ang, states, alpha, beta


def _trig_symbols():
    names = {}
    for n in TRIG:
        s = sp.Symbol(n, real=True)
        names[sp.sin(s)] = sp.Symbol(f"s_{n}", real=True)
        names[sp.cos(s)] = sp.Symbol(f"c_{n}", real=True)
    return names


class _Printer(PythonCodePrinter):
    """Python with small integer powers written as products (x*x is ~3× faster than x**2)."""

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and exp != 0 and abs(int(exp)) <= 6:
            b = self.parenthesize(base, PRECEDENCE["Mul"], strict=False)
            n = abs(int(exp))
            prod = "*".join([b] * n)
            if exp < 0:
                return f"(1.0/{prod})" if n == 1 else f"(1.0/({prod}))"
            # parenthesised: the Mul printer puts powers in denominators as they are ("a/(b*b)")
            return prod if n == 1 else f"({prod})"
        return super()._print_Pow(expr, rational=rational)

    def _print_Rational(self, expr):
        return f"({float(expr.p)}/{float(expr.q)})" if expr.q != 1 else f"{float(expr.p)}"

    def _print_Integer(self, expr):
        return f"{float(expr)}" if abs(int(expr)) > 0 else "0.0"


def _enclosed(text: str) -> bool:
    """True if ``text`` is one parenthesised group, "( … )"."""
    if not (text.startswith("(") and text.endswith(")")):
        return False
    depth = 0
    for i, ch in enumerate(text):
        depth += ch == "("
        depth -= ch == ")"
        if depth == 0 and i < len(text) - 1:
            return False
    return True


def _assign(name: str, rhs: str, indent: int = 4, width: int = 100) -> list[str]:
    """``name = rhs`` as lines of at most ~``width`` characters, broken before + / − and after commas
    (inside parentheses, where Python allows it)."""
    pad = " " * indent
    first = f"{pad}{name} = {rhs}"
    if len(first) <= width:
        return [first]
    body = rhs if _enclosed(rhs) else f"({rhs})"
    inner = body[1:-1]
    pieces, start = [], 0
    i = 0
    while i < len(inner):
        if inner.startswith(" + ", i) or inner.startswith(" - ", i):
            pieces.append(inner[start:i])
            start = i + 1  # the next piece starts with the operator
            i += 3
            continue
        if inner.startswith(", ", i):
            pieces.append(inner[start:i + 1])
            start = i + 2
            i += 2
            continue
        i += 1
    pieces.append(inner[start:])
    cont = pad + "    "
    lines, current = [], ""
    for piece in pieces:
        if current and len(cont) + len(current) + 1 + len(piece) > width:
            lines.append(cont + current)
            current = piece
        else:
            current = f"{current} {piece}" if current else piece
    lines.append(cont + current)
    return [f"{pad}{name} = ("] + lines + [f"{pad})"]


def _verify(source: str, theta_dot_row: str, xs, ps, ang, exprs, n_points: int = 3) -> None:
    """Run the printed function and compare it with the sympy expressions (30 digits) at a few
    random states near the helix: a printing mistake (a lost parenthesis) fails here, not in flight."""
    import math
    import random

    namespace: dict = {"math": math}
    exec(compile(source, f"<lie_{theta_dot_row}>", "exec"), namespace)  # noqa: S102 - our own output
    fn = namespace[f"lie_{theta_dot_row}"]
    rnd = random.Random(20240501)
    for _ in range(n_points):
        rho, th = rnd.uniform(1.0, 5.0), rnd.uniform(-math.pi, math.pi)
        state = [rho * math.cos(th), rho * math.sin(th), rnd.uniform(0.0, 8.0)]
        state += [rnd.uniform(-1.0, 1.0) for _ in range(3)] + [rnd.uniform(-0.5, 0.5) for _ in range(3)]
        state += [rnd.uniform(-0.3, 0.3), rnd.uniform(-0.3, 0.3), rnd.uniform(-3.0, 3.0)]
        state += [rnd.uniform(5.0, 15.0), rnd.uniform(-2.0, 2.0)]
        params = [1.023, 9.81, 0.0095, 0.0095, 0.0186, 3.0, 1.0, 3.0]
        ang_value = math.atan2(state[1], state[0])
        xi1, xi2, eta1, eta2, alpha, beta = fn(*state, ang_value, *params)
        got = list(xi1) + list(xi2) + list(eta1) + list(eta2) + list(alpha) + [b for row in beta for b in row]
        values = {s: sp.Float(v, 30) for s, v in zip(list(xs) + list(ps) + [ang], state + params + [ang_value])}
        for k, (expr, value) in enumerate(zip(exprs, got)):
            want = float(sp.sympify(expr).xreplace(values))
            if not abs(want - value) <= 1e-9 * max(1.0, abs(want)):
                raise AssertionError(f"lie_{theta_dot_row}: output {k} prints as {value!r}, sympy gives {want!r}")


def _function_source(theta_dot_row: str) -> tuple[str, dict]:
    xs, ps, ang, states, alpha, beta = derive(theta_dot_row)
    trig = _trig_symbols()
    flat_states = [e for row in states for e in row]
    flat_beta = [b for row in beta for b in row]
    exprs = [sp.sympify(e).xreplace(trig) for e in flat_states + alpha + flat_beta]
    leftover = set().union(*[e.atoms(sp.Function) for e in exprs])
    if leftover:
        raise AssertionError(f"unexpected functions after substitution: {leftover}")
    subs, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), optimizations="basic")
    pr = _Printer({"fully_qualified_modules": False, "standard": "python3"})
    lines = [
        f"def lie_{theta_dot_row}(",
        f"    {', '.join(STATE_NAMES)},",
        f"    ang, {', '.join(PARAM_NAMES)},",
        "):",
        f'    """Linear states, α and β of the extended system; θ̇ row "{theta_dot_row}" (see module doc)."""',
    ]
    for n in TRIG:
        lines.append(f"    s_{n} = math.sin({n})")
        lines.append(f"    c_{n} = math.cos({n})")
    for sym, e in subs:
        lines.extend(_assign(str(sym), pr.doprint(e)))
    out = [pr.doprint(e) for e in reduced]
    n_states = len(flat_states)
    st, al, be = out[:n_states], out[n_states:n_states + 4], out[n_states + 4:]
    labels = ["xi1", "xi2", "eta1", "eta2"]
    k = 0
    lines.append("    # linear states, eq. (38)")
    for lab, row in zip(labels, states):
        for i in range(len(row)):
            lines.extend(_assign(f"{lab}_{i + 1}", st[k + i]))
        k += len(row)
    lines.append("    # drift, eq. (40)")
    for i in range(4):
        lines.extend(_assign(f"alpha_{i + 1}", al[i]))
    lines.append("    # decoupling matrix, eq. (41): rows h1..h4, columns u1 (= ζ̈1), τφ, τθ, τψ")
    for i in range(4):
        for j in range(4):
            lines.extend(_assign(f"beta_{i + 1}{j + 1}", be[4 * i + j]))
    for lab, row in zip(labels, states):
        lines.append(f"    {lab} = ({', '.join(f'{lab}_{i + 1}' for i in range(len(row)))})")
    lines.append("    alpha = (alpha_1, alpha_2, alpha_3, alpha_4)")
    lines.append("    beta = (")
    for i in range(4):
        lines.append(f"        ({', '.join(f'beta_{i + 1}{j + 1}' for j in range(4))}),")
    lines.append("    )")
    lines.append("    return xi1, xi2, eta1, eta2, alpha, beta")
    ops = int(sum(sp.count_ops(e) for _, e in subs) + sum(sp.count_ops(e) for e in reduced))
    source = "\n".join(lines) + "\n"
    _verify(source, theta_dot_row, xs, ps, ang, flat_states + alpha + flat_beta)
    return source, {"subexpressions": len(subs), "operations": ops}


HEADER = '''\
"""GENERATED by guidance/followers/fl_derive.py with sympy {sympy_version} — do not edit by hand.

Regenerate:  python -m guidance.followers.fl_derive   (check: ... --check)

Lie derivatives of the Feedback Linearisation follower (survey §4.3): for the extended system of
eqs. (27) + (37) (states x, y, z, uʷ, vʷ, wʷ, p, q, r, φ, θ, ψ, ζ1, ζ2; world-frame velocities; no
gyroscopic term) and the outputs of eq. (36) with f_z = climb·ang + z0 (eq. 46, unwrapped: errata 10):

    xi1  = (h1, L_f h1, L_f² h1, L_f³ h1)        eq. (38)
    xi2  = (h2, L_f h2, L_f² h2, L_f³ h2)
    eta1 = (h3, L_f h3, L_f² h3, L_f³ h3)
    eta2 = (h4, L_f h4)
    alpha = (L_f⁴ h1, L_f⁴ h2, L_f⁴ h3, L_f² h4)   eq. (40)
    beta[i][j] = L_gj L_f^(ρi−1) h_i              eq. (41), the 4×4 decoupling matrix

``ang`` is the unwrapped atan2(y, x) (only the values h2, h3 use it).  Two variants of the θ̇ row of
eq. (27) (errata 8): ``lie_consistent`` (q cos φ − r sin φ, eq. 4) and ``lie_printed`` (q cos φ + r sin φ).
Plain float math on purpose (no numpy/sympy at run time).  Size:
{sizes}.
"""

import math

STATE_NAMES = {state_names!r}
PARAM_NAMES = {param_names!r}


'''

FOOTER = '''
LIE = {"consistent": lie_consistent, "printed": lie_printed}
'''


def generate() -> str:
    parts, sizes = [], []
    for variant in ("consistent", "printed"):
        src, info = _function_source(variant)
        parts.append(src)
        sizes.append(f"{variant}: {info['subexpressions']} subexpressions, {info['operations']} operations")
    header = HEADER.format(sympy_version=sp.__version__, sizes=";\n".join(sizes),
                           state_names=STATE_NAMES, param_names=PARAM_NAMES)
    return header + "\n\n".join(parts) + "\n" + FOOTER


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the committed fl_lie.py, do not write")
    ap.add_argument("--output", type=Path, default=OUTPUT)
    args = ap.parse_args(argv)
    text = generate()
    if args.check:
        current = args.output.read_text(encoding="utf-8") if args.output.exists() else ""
        if current != text:
            sys.stderr.write(f"{args.output} is out of date: run python -m guidance.followers.fl_derive\n")
            return 1
        return 0
    args.output.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
