"""`gears study response SCENE -o DIR`: the scene's periodic steady states in one parameter
(docs/periodic.md, "The study").

1. Brute-force sweeps up and down the range from the start-up's end state, on the compiled
   engine where it runs the model: what a run settles to at each value.
2. Seeds: the state the scene's start-up reaches (its t_end, rounded to whole orbit
   periods) and a quiet start (rigid rotation at the mean speed, no twist) at p_start, then
   the sweeps' settled states that differ from those; each is shot to a periodic orbit.
3. Each orbit not on a branch already followed is continued both ways across
   [p_min, p_max] (pseudo-arclength), with its Floquet multipliers, stability and
   bifurcations.
4. DIR/branches.csv, branches.png, orbits.h5, sweeps.csv, report.md.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from rotor import stop
from rotor.periodic.continuation import Settings, continue_branch
from rotor.periodic.floquet import floquet
from rotor.periodic.problem import PeriodicError
from rotor.periodic.shooting import find_orbit, pack

from .family import PARAMETERS, family
from .measures import measures
from .runner import Runner
from .sweep import startups, sweep


@dataclass
class ResponseSettings:
    """The study's settings. ``p_min``, ``p_max``, ``p_start`` in the parameter's unit;
    ``dt`` [s] the step (default the scene's); ``speed`` [rad/s] a held speed (default the
    free speed of the torque balance); ``sweep_points`` per direction; ``settle_periods`` and
    ``sample_periods`` per sweep point; ``ds_max`` the largest continuation step (fraction
    of the range); ``max_points`` per branch direction; ``seed_time`` [s] of the start-up
    seed (default the scene's t_end); ``engine`` of the time runs."""

    parameter: str
    p_min: float
    p_max: float
    p_start: float
    dt: Optional[float] = None
    speed: Optional[float] = None
    sweep_points: int = 12
    settle_periods: int = 200
    sample_periods: int = 12
    ds_max: float = 0.02
    max_points: int = 80
    seed_time: Optional[float] = None
    engine: str = "auto"
    max_branches: int = 6
    startup_points: int = 0


@dataclass
class Branch:
    """A continued branch: its seed's name and its points in the order of p along it."""

    seed: str
    points: list = field(default_factory=list)
    figures: list = field(default_factory=list)


def run_response(scene, settings: ResponseSettings, out_dir: Path, modes=None,
                 say: Callable[[str], None] = print) -> dict:
    """Run the study and write its files; returns the summary (also in report.md)."""
    from .report import write_outputs
    t_start = time.time()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    s = settings
    fam = family(scene, s.parameter, s.p_start, s.dt, modes, s.speed)
    pb = fam.problem(s.p_start)
    model = pb.model
    gear = _gear(model)
    say(f"response of {scene.name} in {s.parameter} [{PARAMETERS[s.parameter]}] over "
        f"[{s.p_min:g}, {s.p_max:g}]: orbit of {pb.period * 1e3:.4g} ms "
        f"({fam.forcing_periods} pulsation period(s), {pb.steps} steps), mean speed "
        f"{fam.mode} at {fam.speed:.6g} rad/s")
    scale = _scale(pb, gear, fam.speed)
    sweeps = []
    if s.sweep_points > 0:
        values = np.linspace(s.p_min, s.p_max, s.sweep_points)
        say(f"sweeps: {s.sweep_points} values up and down, {s.settle_periods} periods to "
            f"settle, {s.sample_periods} sampled")
        q0, v0 = _startup(fam, fam.problem(values[0]), s, say)
        sweeps = sweep(fam, values, gear.name, s.settle_periods, s.sample_periods, q0, v0,
                       engine=s.engine, say=say)
    runups = []
    if s.startup_points > 0:
        values = np.linspace(s.p_min, s.p_max, s.startup_points)
        t_end = s.seed_time if s.seed_time is not None else scene.solver.t_end_s
        say(f"start-ups: {s.startup_points} values, each from rest to {t_end:g} s")
        runups = startups(fam, values, gear.name, t_end, s.sample_periods, s.engine, say)
    branches: list[Branch] = []
    write_outputs(out_dir, scene, s, fam, pb, gear, branches, sweeps + runups,
                  time.time() - t_start)
    cont = Settings(p_min=s.p_min, p_max=s.p_max, ds=s.ds_max / 4, ds_max=s.ds_max,
                    max_points=s.max_points)
    try:
        _follow(fam, pb, s, sweeps, scale, cont, gear, branches, say,
                lambda: write_outputs(out_dir, scene, s, fam, pb, gear, branches,
                                      sweeps + runups, time.time() - t_start))
    except stop.Interrupted:
        # Stopped by a signal: the files hold the sweeps and the branches finished so far.
        write_outputs(out_dir, scene, s, fam, pb, gear, branches, sweeps + runups,
                      time.time() - t_start)
        raise
    summary = write_outputs(out_dir, scene, s, fam, pb, gear, branches, sweeps + runups,
                            time.time() - t_start)
    say(f"gears study response: wrote {out_dir}/branches.csv, branches.png, sections.png, "
        f"orbits.h5, sweeps.csv, report.md ({summary['wall_s']:.0f} s)")
    return summary


def _follow(fam, pb, s, sweeps, scale, cont, gear, branches, say, write):
    """Shoot from each seed and continue the new orbits both ways, appending to
    ``branches`` and calling ``write()`` after each."""
    for name, p_seed, (q0, v0) in _seeds(fam, pb, s, sweeps, say):
        if len(branches) >= s.max_branches:
            break
        fam.phase = _phase_of(fam, pb, q0)
        seed_pb = fam.problem(p_seed)
        try:
            o = find_orbit(seed_pb, _guess(seed_pb, q0, v0, fam.speed), scale)
        except PeriodicError as exc:
            say(f"seed {name} at p = {p_seed:.6g}: no periodic orbit from it ({exc})")
            continue
        fig, _ = measures(o.problem.model, o.run, gear.name, _B0(o.problem.model, gear))
        if _on_a_branch(branches, p_seed, fig):
            say(f"seed {name} at p = {p_seed:.6g}: on a branch already followed")
            continue
        fl = floquet(o.monodromy, seed_pb.rotation)
        say(f"seed {name} at p = {p_seed:.6g}: {fig['class']} orbit, peak load "
            f"{fig['peak_force_N']:.4g} N, {'stable' if fl.stable else 'unstable'} (largest "
            f"|mu| {fl.max_modulus:.4f}); continuing it")
        br = Branch(name)
        scale = orbit_scale(o, scale)
        for direction in (-1.0, 1.0):
            def progress(pt, d=direction):
                say(f"  branch {len(branches)} {'+' if d > 0 else '-'}: p = {pt.p:.6g}, "
                    f"{'stable' if pt.floquet.stable else 'unstable'}"
                    f"{', ' + pt.bifurcation if pt.bifurcation else ''}")
            pts = continue_branch(fam.problem, o, p_seed, scale, cont, direction, progress)
            br.points = (pts[::-1] + br.points[1:]) if direction < 0 else br.points + pts[1:]
        br.figures = [measures(pt.orbit.problem.model, pt.orbit.run, gear.name,
                               _B0(pt.orbit.problem.model, gear))[0] for pt in br.points]
        branches.append(br)
        # The files so far after every branch: a long study stopped keeps what it found.
        write()


def _gear(model):
    gears = [e for e in model.nonlinear if hasattr(e, "w_S") and hasattr(e, "B0")]
    if not gears:
        raise PeriodicError("the response study needs a gear mesh in the scene")
    return gears[0]


def _startup(fam, pb, s, say):
    """The state the scene's start-up reaches at pb's parameter, after whole orbit periods
    (its t_end, or ``seed_time``)."""
    runner = Runner(pb.model, pb.dt, s.engine, say)
    T = pb.period
    t_seed = s.seed_time if s.seed_time is not None else fam.scene.solver.t_end_s
    n = max(1, int(t_seed / T))
    q0, v0 = pb.model.initial_state()
    t0 = time.time()
    q, v, _ = runner.advance(q0, v0, n * T, T)
    say(f"start-up: {n * T:.4g} s from rest on the {runner.engine} engine "
        f"({time.time() - t0:.1f} s)")
    return q, v


def _seeds(fam, pb, s, sweeps, say):
    """(name, p, (q, v)) to shoot from: the start-up's end, a quiet start (rigid rotation
    at the mean speed, S = 0) and a tapping start (S on the forward flank under the mean
    load) at p_start, then the sweeps' settled states whose motion differs from the ones
    before (the attractors the brute force found)."""
    yield "start-up", s.p_start, _startup(fam, pb, s, say)
    yield "quiet", s.p_start, (np.zeros(pb.n), fam.speed * pb.rotation)
    yield "tapping", s.p_start, (_tapping(pb), fam.speed * pb.rotation)
    seen = []
    for sp in sorted(sweeps, key=lambda x: not x.periodic):
        key = (sp.figures["class"], sp.figures["peak_force_N"])
        if any(k[0] == key[0] and abs(k[1] - key[1]) < 0.05 * max(key[1], 1e-9) and
               abs(p - sp.p) < 0.2 * (s.p_max - s.p_min) for k, p in seen):
            continue
        seen.append((key, sp.p))
        yield f"sweep-{sp.direction}", sp.p, (sp.q, sp.v)


def _tapping(pb) -> np.ndarray:
    """A start on the forward flank: the driven shafts turned back along their torsion DOFs
    so that the first mesh's S is B0 plus the static deflection under the mean drive torque
    (a guess for a brief-contact, single-sided orbit)."""
    model = pb.model
    gear = _gear(model)
    motor = next(e for e in model.nonlinear if type(e).__name__ == "_MotorTorque")
    T_mean = abs(motor.motor.T0(abs(pb.speed) or 1.0))
    deflection = T_mean / max(gear.pair.r_p, 1e-9) / gear.k
    w = np.zeros(pb.n)
    w[model.layout.shaft_torsion_indices(gear.pair.gear_shaft)] = 1.0
    return (gear.B0 + deflection) / (gear.w_S @ w) * w


def _B0(model, gear) -> float:
    return next(e for e in model.nonlinear if getattr(e, "name", None) == gear.name).B0


def _on_a_branch(branches, p, fig) -> bool:
    """Whether an orbit at p with the measures ``fig`` lies on a branch already followed
    (its nearest point in p has the same class and peak load within 2 %)."""
    for br in branches:
        near = [(abs(pt.p - p), f) for pt, f in zip(br.points, br.figures)]
        if not near:
            continue
        d, f = min(near, key=lambda x: x[0])
        if d <= 0.05 * max(abs(p), 1e-12) and f["class"] == fig["class"] and \
                abs(f["peak_force_N"] - fig["peak_force_N"]) <= 0.02 * max(fig["peak_force_N"], 1e-9):
            return True
    return False


def _guess(pb, q, v, speed):
    """The unknowns from a state: its rigid rotation set to ``speed`` [rad/s] and its angle
    moved along r to the phase condition's: to zero when nothing turns with the shafts;
    else by whole turns of every shaft only (the forcing sees the angles), the problem's
    phase being the rest (set by :func:`_phase_of`)."""
    v = v + (speed - (pb.motor_row @ v) / (pb.motor_row @ pb.rotation)) * pb.rotation
    angle = pb.motor_row @ q - pb.phase
    if pb.mode == "held":
        turn = 2 * np.pi * _turn_step(pb)
        angle = turn * np.round(angle / turn)
    q0 = q - angle / (pb.motor_row @ pb.rotation) * pb.rotation
    return pack(pb, q0, v, speed, 0.0)


def _phase_of(fam, pb, q) -> float:
    """The phase a held-speed orbit from state q keeps: its motor angle modulo whole turns
    of every shaft (0 in free mode)."""
    if fam.mode != "held":
        return 0.0
    turn = 2 * np.pi * _turn_step(pb)
    return float((pb.motor_row @ q) % turn)


def _turn_step(pb) -> float:
    from .family import _whole_turn_step, shaft_ratios
    ref = next(s for s in pb.model.layout.shafts
               if np.any(pb.motor_row[pb.model.layout.shaft_torsion_indices(s)]))
    return _whole_turn_step(shaft_ratios(pb.model, ref))


def _scale(pb, gear, speed) -> np.ndarray:
    """Sizes of the unknowns: torsion by the backlash angle B0 / r, other DOFs by B0, speeds
    by those over the period; Omega by itself, tau by 1e-3 N m."""
    names = pb.model.dof_names
    radius = max(gear.pair.r_p, gear.pair.r_g)
    qs = np.array([gear.B0 / radius if nm.endswith("theta_x") else gear.B0 for nm in names])
    vs = qs * 2 * np.pi / pb.period
    extra = {"none": [], "free": [max(speed, 1.0)], "held": [1e-3]}[pb.mode]
    return np.concatenate([qs, vs, extra])


def orbit_scale(orbit, guess) -> np.ndarray:
    """Sizes of the unknowns from the orbit itself: each DOF's range over the period (the
    rigid rotation taken out) and its speed's, floored at 1e-3 of the largest range in its
    group (torsion, the rest) and at the first guess's 1e-3; Omega and tau as the guess's.
    The continuation's arclength then weighs every DOF by how much it moves."""
    pb, run = orbit.problem, orbit.run
    n = pb.n
    q = run.q
    if pb.rotation is not None:
        q = q - np.outer(run.t - run.t[0], orbit.omega * pb.rotation)
    qs, vs = np.ptp(q, axis=0), np.ptp(run.v, axis=0)
    torsion = np.array([nm.endswith("theta_x") for nm in pb.model.dof_names])
    out = np.array(guess, float)
    for k, x in enumerate((qs, vs)):
        for group in (torsion, ~torsion):
            if group.any():
                floor = np.maximum(1e-3 * x[group].max(), 1e-3 * out[k * n:(k + 1) * n][group])
                out[k * n:(k + 1) * n][group] = np.maximum(x[group], floor)
    return out
