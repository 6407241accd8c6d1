#!/usr/bin/env python3
"""50-digit reference values of the Schwarzschild map (physics.md section 2) for
tests/accuracy/hard_cases_test.cpp. Needs python3-mpmath (not a build dependency).

theta_src = int du / sqrt(P(u)), P(u) = 1/b^2 - u^2 + 2u^3 (M = 1), over 0..u_o (outgoing) or
0..u_t plus u_o..u_t (ingoing, u_t the smallest positive root of P). The turning point is an
endpoint singularity (1/sqrt) and the near-double root at u = 1/3 is split off so that tanh-sinh
sees it only at an endpoint. Usage: scripts/schwarzschild_reference.py
"""
import mpmath as mp

mp.mp.dps = 50


def theta_src(theta, ro):
    theta, ro = mp.mpf(theta), mp.mpf(ro)
    f = 1 - 2 / ro
    b = ro * mp.sin(theta) / mp.sqrt(f)
    P = lambda u: 1 / b**2 - u**2 + 2 * u**3
    g = lambda u: 1 / mp.sqrt(P(u))
    uo = 1 / ro
    third = mp.mpf(1) / 3

    def quad(a, c):
        pts = [a, c]
        if a < third < c:
            pts = [a, third, c]
        return mp.quad(g, pts, maxdegree=14)

    if theta <= mp.pi / 2:
        return quad(0, uo)
    roots = [r.real for r in mp.polyroots([2, -1, 0, 1 / b**2], maxsteps=400, extraprec=400)
             if abs(r.imag) < mp.mpf(10)**-40 and r.real > 0]
    ut = min(roots)
    return quad(0, ut) + quad(uo, ut)


CASES = [(0.5, 10), (2.0, 10), (2.6, 10), (1.5707963, 3), (0.5, 3), (0.04646708860972827, 2.001),
         (0.05517966772405232, 2.001), (0.05802577690139817, 2.001), (3.0, 1000), (1.0, 6)]

if __name__ == "__main__":
    for th, ro in CASES:
        print(f"    {{{th!r}, {ro!r}, {mp.nstr(mp.re(theta_src(th, ro)), 20)}}},")
