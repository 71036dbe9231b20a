"""Exact piecewise solution of the clearance (backlash) oscillator: the reference of the
accuracy study (coupling.studies.accuracy) and of the tests.

A relative coordinate S between stops at +-B, contact spring with natural frequency omega
and contact-only damping ratio zeta (docs/validation.md). Every regime is linear, so each piece
is closed form; the switch times are found by root finding to machine precision. The
no-pull convention of the gear element is part of the law: a contact ends when the
total force k x + c x' reaches zero, which for zeta = 0 is x = 0.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq


def _contact_piece(x0, v0, omega, zeta):
    """x(t), v(t) of x'' + 2 zeta omega x' + omega^2 x = 0 from (x0, v0)."""
    wd = omega * math.sqrt(1.0 - zeta ** 2)
    s = zeta * omega
    A, Bc = x0, (v0 + s * x0) / wd

    def x(t):
        return np.exp(-s * t) * (A * np.cos(wd * t) + Bc * np.sin(wd * t))

    def v(t):
        e = np.exp(-s * t)
        return e * ((-s * A + wd * Bc) * np.cos(wd * t) + (-s * Bc - wd * A) * np.sin(wd * t))
    return x, v


def exact_clearance(S0, V0, B, omega, zeta, t_end):
    """Pieces of the exact solution from S(0) = S0, S'(0) = V0 inside the gap.

    Returns a list of (t_start, t_stop, kind, function of t -> (S, V)) with kind
    'free', 'forward' or 'reverse', and the list of contact onset times.
    """
    pieces, onsets, t, S, V = [], [], 0.0, float(S0), float(V0)
    while t < t_end:
        if abs(S) < B or (S >= B and V < 0) or (S <= -B and V > 0) or V == 0.0:
            # Free flight to the next stop.
            if V > 0:
                dt = (B - S) / V
            elif V < 0:
                dt = (-B - S) / V
            else:
                dt = math.inf
            stop = min(t + max(dt, 0.0), t_end)
            t0, S_, V_ = t, S, V
            pieces.append((t0, stop, "free", lambda tt, t0=t0, S_=S_, V_=V_:
                           (S_ + V_ * (tt - t0), V_ + 0 * tt)))
            if stop >= t_end:
                break
            t, S = stop, (B if V > 0 else -B)
            onsets.append(t)
        sign = 1.0 if S >= B else -1.0
        x, v = _contact_piece(0.0, sign * V, omega, zeta)
        # Contact ends when the total force, proportional to omega^2 x + 2 zeta omega x',
        # reaches zero (no-pull); it starts at 2 zeta omega x'(0) >= 0.
        def force(tt):
            return omega ** 2 * x(tt) + 2 * zeta * omega * v(tt)
        wd = omega * math.sqrt(1.0 - zeta ** 2)
        lo, hi = 1e-12 / omega, math.pi / wd + 1e-9 / omega
        if zeta == 0.0:
            duration = math.pi / omega
        else:
            duration = brentq(force, lo, hi, xtol=1e-16, rtol=4 * np.finfo(float).eps,
                              maxiter=200)
        t0 = t
        stop = min(t + duration, t_end)
        kind = "forward" if sign > 0 else "reverse"
        pieces.append((t0, stop, kind, lambda tt, t0=t0, sign=sign, x=x, v=v:
                       (sign * (B + x(tt - t0)), sign * v(tt - t0))))
        if stop >= t_end:
            break
        t = stop
        S, V = sign * (B + float(x(duration))), sign * float(v(duration))
        if abs(S) >= B and S * V >= 0:      # left the contact with x ~ 0 by round-off
            S = math.copysign(B, S) - math.copysign(1e-300, S)
    return pieces, onsets


def evaluate(pieces, t):
    """S(t) and V(t) on an array of times (all inside the pieces)."""
    t = np.asarray(t, float)
    S, V = np.full_like(t, np.nan), np.full_like(t, np.nan)
    for t0, t1, _, f in pieces:
        sel = (t >= t0) & (t <= t1)
        if sel.any():
            S[sel], V[sel] = f(t[sel])
    if np.isnan(S).any():
        raise ValueError("times outside the reference solution")
    return S, V
