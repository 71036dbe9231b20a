"""`gears study contrast`: the paper's contrast experiment end to end, on synthetic data.

A "measured" grinder is the scene with perturbed parameters (the product differs from its
model: stiffer teeth, more fan loss, a weaker motor); its run writes the pickup signals and
the accelerometer a test rig would record. `gears measure` turns them into S(t); `gears
compare` sets that measurement against the unperturbed model's run. The same measurement
set against the run it came from shows what the measuring chain itself contributes.

Files in the output folder: model/ and product/ (the two runs), measured/ (`gears
measure`), compare/ (model against measurement), loop/ (the product's run against its own
measurement), report.md.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Callable

from coupling.scene.spec import PickupSpec, Scene

# The product's parameters against the model's: factors on the scene's values.
PERTURBATION = {"contact_stiffness": 1.2, "fan_loss": 1.5, "stall_torque": 0.95}


def perturbed(scene: Scene, factors: dict) -> Scene:
    """The scene with its first mesh's contact stiffness, the quadratic loss named 'fan'
    and the motor's stall torque multiplied by ``factors`` (keys as in PERTURBATION); a
    factor the scene has nothing to apply to is an error (the report would claim it)."""
    from coupling.errors import GearsInputError

    if factors.get("fan_loss", 1.0) != 1.0 and not any(
            l.name == "fan" and l.kind == "quadratic" for l in scene.losses):
        raise GearsInputError(f"{scene.source}: losses: expected a quadratic loss named "
                              "'fan' to perturb")
    if factors.get("stall_torque", 1.0) != 1.0 and (scene.motor is None
                                                    or scene.motor.stall_torque_Nm is None):
        raise GearsInputError(f"{scene.source}: motor.stall_torque_Nm: expected a motor "
                              "with a linear law to perturb")
    g, gears = scene.gears[0], scene.gears
    if factors.get("contact_stiffness", 1.0) != 1.0:
        if g.contact_stiffness_N_per_m is None:
            raise GearsInputError(f"{scene.source}: gears[0].contact_stiffness_N_per_m: "
                                  "expected a contact spring to perturb (its mesh_stiffness "
                                  f"is '{g.mesh_stiffness.kind}')")
        gears = (dataclasses.replace(g, contact_stiffness_N_per_m=g.contact_stiffness_N_per_m
                                     * factors["contact_stiffness"]),) + scene.gears[1:]
    losses = tuple(dataclasses.replace(l, coefficient_Nm_s2_per_rad2=l.coefficient_Nm_s2_per_rad2
                                       * factors.get("fan_loss", 1.0))
                   if l.name == "fan" and l.kind == "quadratic" else l for l in scene.losses)
    motor = scene.motor
    if motor is not None and motor.stall_torque_Nm is not None:
        motor = dataclasses.replace(motor, stall_torque_Nm=motor.stall_torque_Nm
                                    * factors.get("stall_torque", 1.0))
    return dataclasses.replace(scene, gears=gears, losses=losses, motor=motor)


def contrast_study(scene: Scene, out_dir, noise_v: float = 0.01, sample_rate_hz: float = 200e3,
                   factors: dict | None = None, t_end: float | None = None,
                   engine: str = "auto", say: Callable[[str], None] = print,
                   progress: Callable | None = None) -> dict:
    """Run the model and the perturbed product, measure the product's pickups, compare;
    write report.md. Returns {"compare": metrics, "loop": metrics, "measure": report}.
    ``progress(t_end)`` makes the runs' progress reporter (as `gears run` shows it)."""
    from coupling.experiment.compare import compare
    from coupling.experiment.measure import mesh_info_from_json, measure
    from coupling.run.simulate import run_scene

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    factors = dict(PERTURBATION if factors is None else factors)
    gear = scene.gears[0].name
    changes = {"output": dataclasses.replace(scene.output, paraview=False, state_interval_s=0.0)}
    if t_end is not None:
        changes["solver"] = dataclasses.replace(scene.solver, t_end_s=t_end)
    if scene.housing is not None and not scene.housing.modes_file:
        # One modes file for both runs: the perturbation leaves the housing alone.
        changes["housing"] = dataclasses.replace(
            scene.housing, modes_file=str((out / "housing-modes.h5").resolve()))
    model = dataclasses.replace(scene, **changes)
    product = perturbed(model, factors)
    product = dataclasses.replace(product, output=dataclasses.replace(
        product.output, pickups=PickupSpec(gear=gear, sample_rate_Hz=sample_rate_hz,
                                           noise_V=noise_v)))
    say(f"contrast: the model's run ({scene.name})")
    t_run = model.solver.t_end_s
    run_scene(model, out / "model", plots=True, say=say, engine=engine,
              progress=progress(t_run) if progress else None)
    say("contrast: the product's run (" + ", ".join(f"{k} x {v:g}" for k, v in
                                                   factors.items()) + "), with pickups")
    run_scene(product, out / "product", plots=False, say=say, engine=engine,
              progress=progress(t_run) if progress else None)
    say("contrast: measuring the product's pickups")
    info = mesh_info_from_json(out / "product" / "pickups.json")
    report = measure(out / "product" / "pickups.csv", out / "measured", info, say=say)
    say("contrast: the model against the measurement")
    metrics = compare(out / "model", out / "measured", out / "compare", gear=gear, say=say)
    loop = compare(out / "product", out / "measured", out / "loop", gear=gear,
                   S_signal=f"{gear}_S_at_pickups_m", say=say)
    write_report(out / "report.md", scene, factors, noise_v, sample_rate_hz, report,
                 metrics, loop)
    return {"compare": metrics, "loop": loop, "measure": report}


def _num(value, fmt="{:.4g}", scale=1.0) -> str:
    """A figure for the report; '—' where the comparison had none (no revolutions...)."""
    return "—" if value is None else fmt.format(scale * value)


def _row(name, d, key, scale=1.0, fmt="{:.4g}"):
    return (f"| {name} | {_num(d[key]['simulated'], fmt, scale)} | "
            f"{_num(d[key]['measured'], fmt, scale)} |")


def write_report(path: Path, scene, factors, noise_v, sample_rate_hz, report, m, loop):
    """report.md: what was perturbed, the measurement's findings and the metrics."""
    c = m["contact"]
    lines = [
        f"# Contrast experiment on {scene.name}: model against a synthetic measurement", "",
        "The measured product is the scene with " + ", ".join(
            f"{k.replace('_', ' ')} x {v:g}" for k, v in factors.items()) +
        f"; its pickups sampled at {sample_rate_hz:.4g} Hz with white noise of "
        f"{noise_v:g} V on a 1 V tooth-pass waveform; S from `gears measure`, compared "
        "with `gears compare` over "
        f"{m['window_s'][0]:.4g} to {m['window_s'][1]:.4g} s.", "",
        "## The measuring chain",
        f"- tooth passes: pinion {report['pinion']['tooth_passes']}, gear "
        f"{report['gear']['tooth_passes']}; S known from {report['S_known_from_s']:.4g} s; "
        "noise/amplitude estimated " + ", ".join(
            f"{_num(report[m]['noise_to_amplitude'], '{:.3g}')} ({m})" for m in ("pinion", "gear")),
        f"- repairs: {len(report['pinion']['dropped_pulses_repaired_s'])} + "
        f"{len(report['gear']['dropped_pulses_repaired_s'])} dropped, "
        f"{len(report['pinion']['doubled_pulses_removed_s'])} + "
        f"{len(report['gear']['doubled_pulses_removed_s'])} doubled; warnings: "
        + ("; ".join(report["warnings"]) or "none"),
        f"- the measurement against the S its own run's pickups saw (loop/): RMS "
        f"{_num(loop['S_rms_difference_over_B0'], '{:.2f}', 100)} % of B0 — what the chain adds",
        "",
        "## Model against measurement (compare/)", "",
        "| metric | model | measurement |", "|---|---|---|",
        _row("peak-to-peak of S (mm)", m, "S_peak_to_peak_m", 1e3),
        f"| time in contact (from S) | "
        f"{_num(c['simulated']['from_S']['contact_time_fraction'], '{:.3f}')} "
        f"| {_num(c['measured']['contact_time_fraction'], '{:.3f}')} |",
        f"| impacts per pinion revolution (from S) | "
        f"{_num(c['simulated']['from_S']['impacts_per_revolution'], '{:.3f}')} | "
        f"{_num(c['measured']['impacts_per_revolution'], '{:.3f}')} |",
        f"| forward / reverse impacts (from S) | {c['simulated']['from_S']['forward_impacts']}"
        f" / {c['simulated']['from_S']['reverse_impacts']} | "
        f"{c['measured']['forward_impacts']} / {c['measured']['reverse_impacts']} |",
        f"| model's own contact state: time in contact, impacts/rev | "
        f"{_num(c['simulated']['from_contact_state']['contact_time_fraction'], '{:.3f}')}, "
        f"{_num(c['simulated']['from_contact_state']['impacts_per_revolution'], '{:.3f}')} | |",
    ]
    if "accel_rms_m_per_s2" in m:
        lines += [_row("housing acceleration RMS (m/s²)", m, "accel_rms_m_per_s2"),
                  _row("housing acceleration peak (m/s²)", m, "accel_peak_m_per_s2"),
                  _row("largest spectral peak (Hz)", m, "accel_spectral_peak_Hz", fmt="{:.0f}")]
    lines += ["", f"RMS difference of S: {_num(m['S_rms_difference_m'], scale=1e3)} mm = "
              f"{_num(m['S_rms_difference_over_B0'], '{:.1f}', 100)} % of B0 ({m['S_offset']}). A "
              "rattle through the backlash is chaotic: a product that differs from its model "
              "falls out of step with it within a few impacts, so the pointwise difference "
              "is of the order of the rattle itself; the statistics above (travel, time in "
              "contact, impacts per revolution, the acceleration's level and spectrum) are "
              "what model and product can share."]
    if "accel_rms_difference_m_per_s2" in m:
        lines.append(f"RMS difference of the housing acceleration: "
                     f"{_num(m['accel_rms_difference_m_per_s2'])} m/s².")
    lines += ["", "Plots: " + ", ".join(f"compare/{f}" for f in m["files"]
                                        if f.endswith(".png")) +
              ", measured/measured_S.png, measured/measured_speed.png.", ""]
    path.write_text("\n".join(lines))
