"""`gears measure`: S(t) from two magnetic pickups (the paper's contrast experiment)."""
from __future__ import annotations

import argparse
from pathlib import Path

from coupling.cli.common import say
from coupling.errors import GearsInputError


def _mesh_info(args):
    """Teeth and pitch radii for `gears measure`: a scene, else the pickups.json beside
    the signals; options given override either (and alone must give all four)."""
    from dataclasses import replace

    from coupling.experiment.measure import MeshInfo, mesh_info_from_json, mesh_info_from_scene

    given = {k: getattr(args, k) for k in ("pinion_teeth", "gear_teeth", "pinion_radius_m",
                                           "gear_radius_m", "backlash_m")
             if getattr(args, k) is not None}
    sidecar = Path(args.signals).parent / "pickups.json"
    if args.scene:
        from coupling.scene.load import load_scene

        info = mesh_info_from_scene(load_scene(args.scene), args.gear)
    elif sidecar.is_file() and not all(k in given for k in ("pinion_teeth", "gear_teeth",
                                                             "pinion_radius_m",
                                                             "gear_radius_m")):
        info = mesh_info_from_json(sidecar)
        say(f"gears: teeth and pitch radii from {sidecar}")
    else:
        need = ("pinion_teeth", "gear_teeth", "pinion_radius_m", "gear_radius_m")
        missing = [k for k in need if k not in given]
        if missing:
            raise GearsInputError(
                f"{args.signals}: the teeth counts and pitch radii are needed: give --scene "
                f"(and --gear), or " + ", ".join("--" + k.replace("_", "-") for k in missing))
        info = MeshInfo(**given)
        given = {}
    return replace(info, **given)


def _names(text: str) -> list[str]:
    """--columns: comma-separated names, none empty."""
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected comma-separated column names, got {text!r}")
    return names


def _channel_numbers(text: str) -> list[int]:
    """--channels: comma-separated channel numbers from 1."""
    try:
        numbers = [int(n) for n in text.split(",")]
    except ValueError:
        numbers = []
    if not numbers or min(numbers) < 1:
        raise argparse.ArgumentTypeError(f"expected comma-separated channel numbers from 1, "
                                         f"got {text!r}")
    return numbers


def cmd_measure(args) -> int:
    from coupling.experiment.measure import measure

    info = _mesh_info(args)
    out = Path(args.output)
    say(f"gears: measuring {args.signals}: pinion {info.pinion_teeth} teeth, r = "
         f"{info.pinion_radius_m:g} m; gear {info.gear_teeth} teeth, r = "
         f"{info.gear_radius_m:g} m; output in {out}/")
    report = measure(args.signals, out, info, args.reference_m, plots=not args.no_plots,
                     accel_scale=args.accel_scale, waveform_phase=not args.passes_only,
                     columns=args.columns, channels=args.channels, say=say)
    for member in ("pinion", "gear"):
        r = report[member]
        noise = r["noise_to_amplitude"]
        say(f"  {member}: {r['tooth_passes']} tooth passes from {r['first_pass_s']:.6g} to "
             f"{r['last_pass_s']:.6g} s, noise/amplitude "
             f"{'not estimated' if noise is None else format(noise, '.3g')}, "
             f"{len(r['dropped_pulses_repaired_s'])} dropped and "
             f"{len(r['doubled_pulses_removed_s'])} doubled pulses repaired, "
             f"{len(r['doubtful_tooth_periods_s'])} doubtful tooth periods")
    if report["S_peak_to_peak_m"] is not None:
        say(f"  S known from {report['S_known_from_s']:.6g} to {report['S_known_to_s']:.6g} s, "
             f"peak to peak {1e3 * report['S_peak_to_peak_m']:.4g} mm ({report['S_reference']})")
    say(f"gears: wrote {', '.join(report['files'])} to {out}/")
    return 1 if report["warnings"] else 0


def add_parser(sub) -> None:
    """The `gears measure` sub-command."""
    me = sub.add_parser("measure", help="S(t) from two magnetic pickups",
                        description="The paper's contrast experiment: turn two tooth-pass "
                                    "pickup signals (CSV: time_s, pinion_V, gear_V[, "
                                    "accel_m_per_s2]; or WAV: channels pinion, gear[, accel]) "
                                    "into the members' angles, their speeds and the relative "
                                    "displacement S(t) on the pinion's pitch circle "
                                    "(measured.h5, measure.json, PNG plots). Teeth and pitch "
                                    "radii from --scene, from options, or from the "
                                    "pickups.json `gears run` writes beside synthetic pickups. "
                                    "Exit 1 when the result carries warnings.")
    me.add_argument("signals", help="pickup signals: .csv or .wav")
    me.add_argument("-o", "--output", default="results/measure", help="output folder")
    me.add_argument("--scene", help="scene file or built-in name with the gear mesh")
    me.add_argument("--gear", help="the gear mesh of the scene (when it has several)")
    me.add_argument("--pinion-teeth", type=int)
    me.add_argument("--gear-teeth", type=int)
    me.add_argument("--pinion-radius-m", type=float, help="pinion pitch radius [m]")
    me.add_argument("--gear-radius-m", type=float, help="gear pitch radius [m]")
    me.add_argument("--backlash-m", type=float, help="B0 [m], for the plot's levels")
    me.add_argument("--reference-m", type=float,
                    help="the mean level of S [m] (default: its mean is removed)")
    me.add_argument("--accel-scale", type=float, default=1.0,
                    help="[m/s^2] per unit of the accelerometer channel (default 1: a CSV "
                         "column in m/s^2; a WAV file holds counts or volts)")
    me.add_argument("--passes-only", action="store_true",
                    help="interpolate the angle through the tooth passes instead of reading "
                         "it from the waveform between them (steadier on a noisy signal when "
                         "nothing moves faster than the tooth-pass rate; misses what does)")
    me.add_argument("--columns", type=_names,
                    help="a CSV's header names of time [s], pinion [V], gear [V][, "
                         "accelerometer], comma-separated (default: time_s,pinion_V,gear_V "
                         "and accel_m_per_s2 if present); the CSV may use , ; or tab")
    me.add_argument("--channels", type=_channel_numbers,
                    help="a WAV's channel numbers, from 1, of pinion, gear[, accelerometer] "
                         "(default 1,2[,3])")
    me.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    me.set_defaults(func=cmd_measure)
