"""Derive the Tube Maps closed form (paper Eq. 8, Eqs. 24-26) and write its coefficient tables.

Run:  python tools/derive_tube.py            # rewrites taichi_tube/boundary/tube_tables.py
      python tools/derive_tube.py --check    # exits 1 if the committed tables differ

Derivation (our own; the printed Appendix C is not a correct second-order expansion)
------------------------------------------------------------------------------------
Units: h = 1 (rho_B is scale-free given kappa*h). Curvature in docs/conventions.md's convention
(solid sphere seen from the fluid: H = +1/R), which is the paper's kappa with its sign flipped.

1. Co-area (|grad Phi| = 1 in the tubular neighbourhood):
       rho_B(d) = int gamma(s) F(s) ds,   F(s) = int_{Phi = s} W(|x - y|) dA(y),
   F(s) is the kernel integral over the offset surface Phi = s, seen from distance z = d - s
   along its normal. The offset surface has principal curvatures kappa_i / (1 + kappa_i s), so
   H(s) = H - (2H^2 - K) s + O(kappa^3),  K(s) = K + O(kappa^3).

2. Kernel integral over a surface with curvatures (H, K) at distance z, to second order.
   Graph over the tangent plane: y = (u, v, -Q/2), Q = kappa_1 u^2 + kappa_2 v^2, particle at z n.
   |x - y|^2 = p^2 + z^2 + zQ + Q^2/4,  dA = (1 + (kappa_1^2 u^2 + kappa_2^2 v^2)/2) du dv.
   With w(tau) = W(sqrt(tau)), tau = p^2 + z^2, the Taylor expansion w + w' delta + w'' delta^2 / 2,
   the angular means <Q> = p^2 H, <Q^2> = p^4 (3H^2/2 - K/2), <dA - 1> = p^2 (H^2 - K/2)
   and integration by parts in tau (boundary terms vanish: W, W' are 0 at the support radius):
       G(z) = A0(z) [1 - z H + (3H^2/2 - K/2) z^2] + (H^2 - K)/4 * M1(z),
       A0(z) = 2 pi int_{|z|}^1 t W(t) dt,   M1(z) = 2 pi int_{|z|}^1 t (t^2 - z^2) W(t) dt.
   Check: a sphere (K = H^2) gives A0 (1 - zH + z^2 H^2), the expansion of its exact A0 / (1 + zH).

3. Insert H(s), integrate against gamma(s) = 1 - f s (s < 1/f), collect by curvature monomial:
       rho_B = P0 + H P1 + H^2 P2 + K P3,  with z = d - s and
       P0 = int g A0,  P1 = -int g z A0,
       P2 = int g [2 z s + 3 z^2 / 2] A0 + int g M1 / 4,
       P3 = -int g [z s + z^2 / 2] A0 - int g M1 / 4.
   Each P_k is a piecewise polynomial (degree <= 9) in y = d - 1/f with knots y = -1, -1/2, 0, 1/2, 1
   (zero for y >= 1). With s = 1/f + sigma, gamma = -f sigma, every coefficient is a Laurent
   polynomial in the cut-off factor f, which is what the tables store.

The paper's literal Appendix C (Eqs. 20-38) is derived the same way as a named variant "paper",
with its printed prefactor (Eq. 21) in its own curvature sign, lambda_B = 1 (Eq. 22 leaves it
unspecified) and the integration range of Eq. 24.
"""
from __future__ import annotations

import argparse
import pathlib
import sys

import sympy as sp

OUT = pathlib.Path(__file__).resolve().parents[1] / "taichi_tube" / "boundary" / "tube_tables.py"
Y_KNOTS = [-1, sp.Rational(-1, 2), 0, sp.Rational(1, 2), 1]   # piece i: [Y_KNOTS[i-1], Y_KNOTS[i]], piece 0 = (-inf, -1]
DEGREE = 10                                                     # coefficients per polynomial (degree <= 9)

t, a, y, sig, f = sp.symbols("t a y sigma f", real=True)
SIGMA = 8 / sp.pi                                               # cubic spline normalisation at h = 1
W_IN = SIGMA * (6 * t**3 - 6 * t**2 + 1)                        # 0 <= t <= 1/2
W_OUT = SIGMA * 2 * (1 - t) ** 3                                # 1/2 <= t <= 1
HALF = sp.Rational(1, 2)


def radial_moment(weight):
    """2 pi int_a^1 weight(t) W(t) dt as (inner, outer) polynomials in a = |z| (a <= 1/2, a >= 1/2)."""
    inner = 2 * sp.pi * (sp.integrate(weight * W_IN, (t, a, HALF)) + sp.integrate(weight * W_OUT, (t, HALF, 1)))
    outer = 2 * sp.pi * sp.integrate(weight * W_OUT, (t, a, 1))
    return sp.expand(inner), sp.expand(outer)


A0 = radial_moment(t)                    # Appendix B.1
M1 = radial_moment(t * (t**2 - a**2))


def on_region(pair, z_mid):
    """The polynomial in z of an |z|-moment on the sub-interval whose midpoint has z = z_mid."""
    poly = pair[0] if abs(z_mid) <= HALF else pair[1]
    return poly.subs(a, z if z_mid >= 0 else -z)


z = sp.Symbol("z", real=True)


def integrate_pieces(integrand_of, cap_of_y):
    """For each y-piece, int of integrand(sigma, y) over sigma in [y - 1, min(y + 1, cap)], split at kernel knots.

    integrand_of(z_mid) returns a sympy expression in (sigma, y, f) valid on the sub-interval.
    Returns a list of 5 expressions in y (pieces 0..4)."""
    out = []
    for i in range(5):
        y0 = Y_KNOTS[0] - 1 if i == 0 else (Y_KNOTS[i - 1] + Y_KNOTS[i]) / 2
        lo_val, hi_val = y0 - 1, min(y0 + 1, cap_of_y.subs(y, y0))
        knots = [y - 1, y - HALF, y, y + HALF, y + 1, cap_of_y]
        pts = sorted({k for k in knots if lo_val <= k.subs(y, y0) <= hi_val}, key=lambda e: e.subs(y, y0))
        total = 0
        for lo, hi in zip(pts[:-1], pts[1:]):
            mid_sig = (lo.subs(y, y0) + hi.subs(y, y0)) / 2
            z_mid = y0 - mid_sig
            expr = sp.expand(integrand_of(z_mid))
            total += sp.integrate(expr, (sig, lo, hi))
        out.append(sp.expand(total))
    return out


def tube_variant():
    """Our second-order expansion, step 3 of the module docstring, in sigma = s - 1/f."""
    s = sig + 1 / f
    zz = y - sig
    gamma = -f * sig

    def term(kind):
        def integrand(z_mid):
            a0 = on_region(A0, z_mid).subs(z, zz)
            m1 = on_region(M1, z_mid).subs(z, zz)
            return {
                0: gamma * a0,
                1: -gamma * zz * a0,
                2: gamma * (2 * zz * s + sp.Rational(3, 2) * zz**2) * a0 + gamma * m1 / 4,
                3: -gamma * (zz * s + zz**2 / 2) * a0 - gamma * m1 / 4,
            }[kind]
        return integrand
    return [integrate_pieces(term(k), sp.Integer(0)) for k in range(4)]


# Appendix C, Eqs. 33-38 as printed (q = |t| / h, h = 1).
q = sp.Symbol("q")
PAPER_A0 = (16 * (sp.Rational(875, 10000) - HALF * q**2 + sp.Rational(3, 2) * q**4 - sp.Rational(6, 5) * q**5),
            16 * (sp.Rational(1, 10) - q**2 + 2 * q**3 - sp.Rational(3, 2) * q**4 + sp.Rational(2, 5) * q**5))
PAPER_A2 = ((-31 + 196 * q**2 - 560 * q**4 + 1120 * q**6 - 768 * q**7) / 35,
            (-32 + 224 * q**2 - 1120 * q**4 + 1792 * q**5 - 1120 * q**6 + 256 * q**7) / 35)


def paper_variant():
    """Appendix C literally: int gamma(d+t) A(d+t) A0(|t|) dt + B int gamma(d+t) A2(|t|) dt.

    Its H is the paper's (H_paper = -H); A(s) = 1 + H_p d/2 - H_p s/2 + (2K + H_p^2/2) s^2 (Eq. 21),
    B = lambda_B (3 H_p^2/16 - K/16) with lambda_B = 1 (Eq. 22), t in [-h, min(h, h/f - d)] (Eq. 24).
    With t = s - d = -z, i.e. t = sigma - y, the substitution reuses integrate_pieces."""
    tt = sig - y
    d = y + 1 / f
    gamma = -f * sig

    def term(kind):
        def integrand(z_mid):
            qq = -tt if z_mid >= 0 else tt           # |t| on this sub-interval (t = -z)
            region = 0 if abs(z_mid) <= HALF else 1
            a0 = PAPER_A0[region].subs(q, qq)
            a2 = PAPER_A2[region].subs(q, qq)
            # A(d+t) with H_p = -H:  1 + H t/2 + (2K + H^2/2)(d+t)^2
            return {
                0: gamma * a0,
                1: gamma * tt / 2 * a0,
                2: gamma * (d + tt) ** 2 / 2 * a0 + sp.Rational(3, 16) * gamma * a2,
                3: gamma * 2 * (d + tt) ** 2 * a0 - sp.Rational(1, 16) * gamma * a2,
            }[kind]
        return integrand
    return [integrate_pieces(term(k), sp.Integer(0)) for k in range(4)]


def laurent_tables(pieces_per_poly):
    """{power of f: [poly][piece][power of y] floats} from the sympy expressions."""
    tables: dict[int, list] = {}
    for k, pieces in enumerate(pieces_per_poly):
        for i, expr in enumerate(pieces):
            poly = sp.Poly(sp.expand(expr * f**4), y, f)      # shift so every f power is >= 0
            for (py, pf), coeff in poly.terms():
                m = pf - 4
                if py >= DEGREE:
                    raise RuntimeError(f"degree {py} exceeds the table size {DEGREE}")
                tab = tables.setdefault(m, [[[0.0] * DEGREE for _ in range(5)] for _ in range(4)])
                tab[k][i][py] = float(sp.N(coeff, 30))
    return dict(sorted(tables.items()))


def render(variants):
    lines = ['"""Generated by tools/derive_tube.py: do not edit by hand (rerun the script).',
             "",
             "TABLES[variant][m][k][i][j]: coefficient of f**m * y**j in polynomial P_k on piece i, where",
             "rho_B = P0 + (H h) P1 + (H h)^2 P2 + (K h^2) P3, y = d/h - 1/f, f the gamma cut-off factor,",
             "pieces i = 0..4 are y <= -1, [-1, -1/2], [-1/2, 0], [0, 1/2], [1/2, 1]; rho_B = 0 for y >= 1.",
             '"""', "", "TABLES = {"]
    for name, tables in variants.items():
        lines.append(f"    {name!r}: {{")
        for m, tab in tables.items():
            lines.append(f"        {m}: [")
            for poly in tab:
                lines.append("            [")
                for piece in poly:
                    lines.append("                [" + ", ".join(repr(c) for c in piece) + "],")
                lines.append("            ],")
            lines.append("        ],")
        lines.append("    },")
    lines.append("}")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the committed tables instead of writing")
    args = ap.parse_args(argv)
    text = render({"tube": laurent_tables(tube_variant()), "paper": laurent_tables(paper_variant())})
    if args.check:
        same = OUT.read_text() == text
        print("tables up to date" if same else f"{OUT} differs from a fresh derivation")
        return 0 if same else 1
    OUT.write_text(text)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
