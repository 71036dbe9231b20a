"""A run's synthetic pickups (scene key output.pickups): the S they see added to the run's
signals, and the signal files with their pickups.json written beside its results.
"""
from __future__ import annotations

from coupling.experiment.signals import write_signals
from coupling.experiment.synthesis import pickup_angles, pickup_signals


def _pair(scene, gear: str):
    from coupling.scene.build import build_elements

    return next(e for e in build_elements(scene) if getattr(e, "name", None) == gear
                and hasattr(e, "pinion_teeth"))


def add_seen_S(scene, result) -> str:
    """Add to a run's signals the S its pickups see, ``<gear>_S_at_pickups_m`` [m]:
    r_p phi_p - r_g phi_g with the pitch errors sampled at the teeth (the element's own S
    may jump within a tooth pitch, which no pickup resolves). Returns the name."""
    pair = _pair(scene, scene.output.pickups.gear)
    phi_p, phi_g = pickup_angles(result, pair)
    name = f"{pair.name}_S_at_pickups_m"
    result.signals[name] = pair.r_p * phi_p - pair.r_g * phi_g
    return name


def write_run_pickups(scene, result, out_dir, say=None) -> list:
    """Write the synthetic pickup signals of a run (scene key output.pickups) and their
    description ``pickups.json`` (teeth, pitch radii, B0, sample rate, noise: what
    `gears measure` needs to read them back) into ``out_dir``. Returns the files."""
    import json
    from pathlib import Path

    spec = scene.output.pickups
    pair = _pair(scene, spec.gear)
    accel = None
    if scene.housing is not None and scene.housing.sensors:
        sensor = spec.accelerometer or scene.housing.sensors[0].name
        accel = f"housing_{sensor}_accel_{spec.accelerometer_axis}_m_per_s2"
        if accel not in result.signals:
            if say:
                say(f"pickup signals: no accelerometer channel ({accel} was not recorded)")
            accel = None
    signals = pickup_signals(result, pair, spec.sample_rate_Hz, spec.amplitude_V,
                             spec.noise_V, spec.seed, accel, spec.kind)
    path = Path(out_dir) / spec.file
    write_signals(signals, path)
    info = {"scene": scene.name, "gear": spec.gear, "file": spec.file,
            "pinion_teeth": pair.pinion_teeth, "gear_teeth": pair.gear_teeth,
            "pinion_radius_m": pair.r_p, "gear_radius_m": pair.r_g, "backlash_m": pair.B0,
            "sample_rate_Hz": spec.sample_rate_Hz, "amplitude_V": spec.amplitude_V,
            "noise_V": spec.noise_V, "seed": spec.seed, "kind": spec.kind,
            "accelerometer": accel or "",
            "waveform": ("u = A sin(N phi) + noise" if spec.kind == "active" else
                         "u = A (phi' / max |phi'|) sin(N phi) + noise") +
                        ", phi = rotation + tooth pitch error / r (errors sampled at the "
                        "teeth, interpolated between them)"}
    info_path = Path(out_dir) / "pickups.json"
    info_path.write_text(json.dumps(info, indent=2) + "\n")
    if say:
        say(f"pickup signals: {path} ({len(signals['time_s'])} samples at "
            f"{spec.sample_rate_Hz:.4g} Hz, noise {spec.noise_V:g} V)")
    return [path, info_path]
