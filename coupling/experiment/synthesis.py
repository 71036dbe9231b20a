"""Synthetic magnetic pickup signals of a run's motion.

A pickup sees one period of its waveform per tooth passing, so its voltage is
u(t) = A sin(N phi(t)) + noise, with phi the member's rotation (in its meshing sense) plus
its pitch error expressed as an angle, E / r: the teeth themselves carry the error.

Units: SI (s, rad, m, V).
"""
from __future__ import annotations

import numpy as np


def synthesize(t, angle, teeth: int, amplitude: float = 1.0, noise: float = 0.0,
               seed: int = 0, kind: str = "active") -> np.ndarray:
    """Pickup voltage [V] at times ``t`` [s] for a member at ``angle`` [rad] (its rotation
    in the meshing sense, pitch error included as an angle); ``noise`` is the standard
    deviation of white Gaussian noise [V]. ``kind`` 'variable-reluctance': the voltage is
    the rate of change of the flux, so its amplitude follows the speed, ``amplitude`` at
    the largest speed (the quarter period it lags by is the same for every tooth: a
    constant angle, which S's mean removal takes away; it is left out)."""
    rng = np.random.default_rng(seed)
    angle = np.asarray(angle, float)
    u = amplitude * np.sin(teeth * angle)
    if kind == "variable-reluctance":
        speed = np.gradient(angle, np.asarray(t, float))
        u *= speed / max(np.abs(speed).max(), 1e-300)
    elif kind != "active":
        raise ValueError(f"pickup kind: expected 'active' or 'variable-reluctance', got {kind!r}")
    return u + noise * rng.standard_normal(len(u)) if noise > 0 else u


# ------------------------------------------------------------------ the simulated side
def rotation_names(gear: str) -> tuple[str, str]:
    """The recorded rotations [rad] of a mesh's members in their meshing sense."""
    return f"{gear}_pinion_rotation_rad", f"{gear}_gear_rotation_rad"


def rotation_probes(impact) -> list:
    """Probes (name, row, 'displacement') of a GearImpact's member rotations in their
    meshing sense, theta_p and sigma_g theta_g (rotor.gear): linear rows, so that both
    engines record them like any probe."""
    p, g = rotation_names(impact.name)
    return [(p, np.asarray(impact.w_theta_p, float), "displacement"),
            (g, impact.sigma_g * np.asarray(impact.w_theta_g, float), "displacement")]


def tooth_errors(error, teeth: int, rotation) -> np.ndarray:
    """Pitch error [m] of the teeth as a pickup sees them at ``rotation`` [rad]: the
    member's error E sampled at its N tooth positions and interpolated linearly between
    them. The element's E(theta) is the error of the tooth in mesh, which may jump
    within a tooth pitch (the paper's sawtooth); a pickup sees tooth flanks only, so its
    phase between two teeth is the interpolation."""
    pitch = 2 * np.pi / teeth
    table = np.array([error(k * pitch)[0] for k in range(teeth + 1)])
    x = np.mod(np.asarray(rotation, float), 2 * np.pi) / pitch
    k = np.minimum(x.astype(int), teeth - 1)
    return table[k] + (x - k) * (table[k + 1] - table[k])


def pickup_angles(result, pair) -> tuple[np.ndarray, np.ndarray]:
    """Each member's angle [rad] as its pickup sees it, rotation + tooth error / r, from
    the rotations a run recorded (:func:`rotation_probes`) and the GearPair ``pair``."""
    name_p, name_g = rotation_names(pair.name)
    th_p, th_g = result.signals[name_p], result.signals[name_g]
    return (th_p + tooth_errors(pair.error_p, pair.pinion_teeth, th_p) / pair.r_p,
            th_g + tooth_errors(pair.error_g, pair.gear_teeth, th_g) / pair.r_g)


def pickup_signals(result, pair, sample_rate_hz: float, amplitude_v: float = 1.0,
                   noise_v: float = 0.0, seed: int = 0, accel_signal: str | None = None,
                   kind: str = "active") -> dict:
    """The two pickups' voltages [V] at ``sample_rate_hz`` over the run (and the named
    recorded acceleration as the accelerometer channel [m/s^2]): the members' angles are
    interpolated from the recording by cubic splines (they are smooth: their second
    derivative is the angular acceleration)."""
    from scipy.interpolate import CubicSpline

    t = result.t
    ts = np.arange(t[0], t[-1], 1.0 / sample_rate_hz)
    phi_p, phi_g = pickup_angles(result, pair)
    out = {"time_s": ts,
           "pinion_V": synthesize(ts, CubicSpline(t, phi_p)(ts), pair.pinion_teeth,
                                  amplitude_v, noise_v, seed, kind),
           "gear_V": synthesize(ts, CubicSpline(t, phi_g)(ts), pair.gear_teeth,
                                amplitude_v, noise_v, seed + 1, kind)}
    if accel_signal:
        out["accel_m_per_s2"] = np.interp(ts, t, result.signals[accel_signal])
    return out
