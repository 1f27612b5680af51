"""The root bracketing of the critical-speed search, shared by the point search
(:class:`maglev_core.analysis.search.CriticalSpeedSolver`) and its batched kernel
(:mod:`maglev_core.analysis.batch`): the golden-section bump check between grid samples and
Brent's method on the first bracket."""
from __future__ import annotations

import math


def brent(f, a, b, fa, fb, xtol):
    """Brent's root finder on a bracket [a, b] with f(a) < 0 <= f(b)."""
    c, fc = a, fa
    d = e = b - a
    for _ in range(100):
        if (fb > 0) == (fc > 0):
            c, fc = a, fa
            d = e = b - a
        if abs(fc) < abs(fb):
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tol = 2e-16 * abs(b) + 0.5 * xtol
        m = 0.5 * (c - b)
        if abs(m) <= tol or fb == 0.0:
            return b
        if abs(e) >= tol and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:
                p, q = 2.0 * m * s, 1.0 - s
            else:
                q, r = fa / fc, fb / fc
                p = s * (2.0 * m * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0:
                q = -q
            p = abs(p)
            if 2.0 * p < min(3.0 * m * q - abs(tol * q), abs(e * q)):
                e, d = d, p / q
            else:
                d = e = m
        else:
            d = e = m
        a, fa = b, fb
        b += d if abs(d) > tol else math.copysign(tol, m)
        fb = f(b)
    return b


def refine_bumps(f, rs, fs):
    """Look between grid samples for an instability window the grid stepped over.

    An eigenvalue can cross into the right half-plane and back between two
    samples (e.g. C_theta = 1.2, kp 1800, kd 230: unstable only from 832 to
    ~890 km/h). Around every local maximum of the sampled margin (the last
    sample included) the maximum is found by golden-section search; if it
    is non-negative, the first crossing lies between the left sample and it.
    Returns a bracket (a, b, f(a), f(b)) or None.
    """
    n = len(rs)
    for i in range(1, n):
        left_ok = fs[i] >= fs[i - 1]
        right_ok = i == n - 1 or fs[i] >= fs[i + 1]
        if not (left_ok and right_ok):
            continue
        a, b = rs[i - 1], (rs[i + 1] if i + 1 < n else rs[i])
        # golden-section maximisation on [a, b]
        gr = 0.6180339887498949
        x1, x2 = b - gr * (b - a), a + gr * (b - a)
        f1, f2 = f(x1), f(x2)
        for _ in range(40):
            if f1 >= 0.0:
                return rs[i - 1], x1, fs[i - 1], f1
            if f2 >= 0.0:
                return rs[i - 1], x2, fs[i - 1], f2
            if b - a < 1e-4 * max(b, 1e-12):
                break
            if f1 > f2:
                b, x2, f2 = x2, x1, f1
                x1 = b - gr * (b - a)
                f1 = f(x1)
            else:
                a, x1, f1 = x1, x2, f2
                x2 = a + gr * (b - a)
                f2 = f(x2)
    return None
