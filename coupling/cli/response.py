"""`gears study response SCENE`: periodic steady states, their stability and branches in
one parameter, beside brute-force sweeps (coupling.studies.response, docs/periodic.md)."""
from __future__ import annotations

from pathlib import Path

from coupling.cli.common import say
from coupling.errors import GearsInputError


def default_range(scene, parameter: str):
    """(p_min, p_max, p_start) for a parameter when the options do not give them: around
    the scene's own value (docs/periodic.md)."""
    if parameter == "forcing-frequency":
        f = 2.0 * scene.motor.mains_frequency_Hz
        return 0.5 * f, 2.5 * f, f
    if parameter == "torque":
        T = scene.motor.stall_torque_Nm
        return 0.25 * T, 2.0 * T, T
    if parameter == "backlash":
        B = scene.gears[0].backlash_m
        return 0.25 * B, 2.0 * B, B
    if parameter == "damping-ratio":
        return 0.0, 0.1, 0.0
    if parameter == "restitution":
        return 0.5, 1.0, 1.0
    if parameter == "mesh-damping":
        return 0.0, 100.0, scene.gears[0].contact_damping_N_s_per_m
    raise GearsInputError(f"--parameter: unknown {parameter!r}")


def study_response(scene, args, out: Path, modes=None) -> int:
    from coupling.studies.response.family import PARAMETERS
    from coupling.studies.response.study import ResponseSettings, run_response

    if args.parameter not in PARAMETERS:
        raise GearsInputError(f"--parameter: expected one of {', '.join(PARAMETERS)}, got "
                              f"{args.parameter!r}")
    if scene.motor is None or not scene.gears:
        raise GearsInputError(f"{scene.source}: motor, gears: the response study needs a "
                              "pulsating [motor] and a gear mesh")
    lo, hi, start = default_range(scene, args.parameter)
    if args.range is not None:
        lo, hi = _pair(args.range, "--range")
        start = min(max(start, lo), hi)
    if args.start is not None:
        start = args.start
    if not lo <= start <= hi or not lo < hi:
        raise GearsInputError(f"--range/--start: expected p_min < p_max and the start inside, "
                              f"got [{lo:g}, {hi:g}] and {start:g}")
    quick = args.quick
    settings = ResponseSettings(
        args.parameter, lo, hi, start, dt=args.dt, speed=args.speed,
        sweep_points=args.sweep_points if args.sweep_points is not None else (4 if quick else 12),
        settle_periods=args.settle_periods or (30 if quick else 200),
        sample_periods=8 if quick else 12, ds_max=args.ds_max,
        max_points=args.max_points or (6 if quick else 40), seed_time=args.seed_time,
        engine=args.engine or "auto", startup_points=args.startup_points)
    say(f"gears study response: {scene.name!r} in {args.parameter} over [{lo:g}, {hi:g}] "
        f"[{PARAMETERS[args.parameter]}]; output in {out}/")
    run_response(scene, settings, out, modes=modes, say=say)
    return 0


def _pair(text: str, option: str):
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise GearsInputError(f"{option}: expected two comma-separated numbers, got {text!r}") \
            from None
    return a, b


def add_arguments(st) -> None:
    """The response study's options of `gears study`."""
    st.add_argument("--parameter", default="forcing-frequency",
                    help="response: the continuation parameter: forcing-frequency [Hz] (the "
                         "torque pulsation 2 f_m), torque [N m] (stall torque), mesh-damping "
                         "[N s/m], damping-ratio [-], restitution [-] (Hunt-Crossley e), "
                         "backlash [m]")
    st.add_argument("--range", help="response: p_min,p_max (default around the scene's value)")
    st.add_argument("--start", type=float, help="response: the value the seeds are shot at")
    st.add_argument("--dt", type=float, help="response: time step [s] (default the scene's)")
    st.add_argument("--speed", type=float,
                    help="response: hold the mean speed [rad/s] (default: the torque balance's)")
    st.add_argument("--sweep-points", type=int, dest="sweep_points",
                    help="response: brute-force values per direction (0: none)")
    st.add_argument("--settle-periods", type=int, dest="settle_periods",
                    help="response: orbit periods each sweep value settles for")
    st.add_argument("--ds-max", type=float, default=0.2, dest="ds_max",
                    help="response: largest continuation step (scaled units)")
    st.add_argument("--max-points", type=int, dest="max_points",
                    help="response: orbits per branch and direction")
    st.add_argument("--seed-time", type=float, dest="seed_time",
                    help="response: how long the start-up seed runs [s] (default t_end)")
    st.add_argument("--startup-points", type=int, default=0, dest="startup_points",
                    help="response: values at which the scene's start-up from rest runs to "
                         "its t_end (which branch a run-up falls on; default none)")
    st.add_argument("--engine", default=None, choices=["auto", "native", "python"],
                    help="response: engine of the time runs (sweeps, seed; default auto: "
                         "native where the kernel runs the model); accuracy: the engine "
                         "of the schemes' runs (default native; python: the reference "
                         "engine)")
