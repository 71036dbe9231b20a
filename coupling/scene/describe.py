"""What a scene contains, in words: its DOFs, elements, housing and what it leaves out
(printed by `gears check` and `gears demo`)."""
from __future__ import annotations


def describe_scene(scene) -> str:
    """What the model of a scene contains and what it leaves out."""
    from coupling.scene.build import build_rotor

    model = build_rotor(scene)
    lay = model.layout
    lines = [f"scene {scene.name!r} ({scene.source})"]
    if scene.scene.description:
        lines.append(f"  {scene.scene.description}")
    kind = "torsion only" if lay.torsion_only else "axial, lateral, bending and torsion"
    lines.append(f"model: {kind}; {lay.n} DOF")
    for name, d in lay.dofs.items():
        beam = "" if lay.torsion_only else f"{len(d.beam_x) - 1} beam elements ({5 * len(d.beam_x)} DOF), "
        t_el = len(d.torsion_x) - 1
        tors = "rigid in torsion (1 DOF)" if t_el == 0 else f"{t_el} torsion elements ({len(d.torsion_x)} DOF)"
        lines.append(f"  shaft {name}: {beam}{tors}")
    lines.append("elements:")
    for d in scene.disks:
        lines.append(f"  disk {d.name} on {d.shaft} at {d.position_m} m: m = {d.mass_kg} kg, "
                     f"Ip = {d.Ip_kg_m2} kg m^2")
    for b in scene.bearings:
        axial = (f"axial k1 = {b.axial_k1_N_per_m:g} N/m" + (
            f", k2 = {b.k2:g} N/m beyond {b.axial_knee_m} m" if b.k2 != b.axial_k1_N_per_m else ""))
        lines.append(f"  bearing {b.name} on {b.shaft} at {b.position_m} m to {b.seat}: "
                     f"radial k = {b.radial_stiffness_N_per_m:g} N/m, {axial}")
    for g in scene.gears:
        law = (f"Hunt-Crossley e = {g.restitution:g} at {g.restitution_speed_m_per_s:g} m/s"
               if g.contact_law == "hunt-crossley" else
               f"C_g = {g.contact_damping_N_s_per_m:g} N s/m")
        ms = g.mesh_stiffness
        k = (f"k = {g.contact_stiffness_N_per_m:g} N/m" if ms.kind == "constant" else
             f"mesh stiffness {ms.kind}" + (f" (mean {g.contact_stiffness_N_per_m:g} N/m)"
                                            if ms.kind == "harmonics" else ""))
        helix = f", helix {g.helix_angle_deg:g} deg" if g.type == "helical" else ""
        ste = (f", transmission error: {g.transmission_error.kind}"
               if g.transmission_error.kind != "none" else "")
        lines.append(f"  gear mesh {g.name} ({g.type}{helix}): {g.pinion.teeth}/{g.gear.teeth} "
                     f"teeth, {k}, B0 = {g.backlash_m:g} m, {law}, pitch errors: "
                     f"{g.pitch_error.kind}{ste}")
    for l in scene.losses:
        lines.append(f"  loss {l.name} ({l.kind}) on {l.shaft}: c = {l.coefficient:g}")
    if scene.motor:
        lines.append(f"  motor on {scene.motor.shaft} at {scene.motor.position_m} m")
    sv = scene.solver
    lines.append(f"solver: {sv.scheme}, dt = {sv.dt_s:g} s, t_end = {sv.t_end_s:g} s "
                 f"({int(round(sv.t_end_s / sv.dt_s))} steps), rtol = {sv.rtol:g}")
    left = []
    if scene.housing is None:
        left.append("no housing: bearings are grounded, nothing of FEniCSx is imported or built")
    else:
        h = scene.housing
        how = {"condensed": "condensed (modal coordinates solved with the rotor, no exchange)",
               "fixed-point": "fixed-point exchange of seat motion and bearing forces",
               "aitken": "Aitken-relaxed exchange of seat motion and bearing forces"}[h.coupling]
        lines.append(f"housing: {h.cad} ({h.formulation}), "
                     + (f"{h.n_modes} modes" if h.n_modes else "")
                     + (f" up to {h.f_max_Hz:g} Hz" if h.f_max_Hz else "")
                     + f", coupling {how}")
        if h.n_modes:
            lines.append(f"  adds {h.n_modes} modal DOF"
                         + (f" and up to {3 * len(h.seats)} static-correction DOF at the seats"
                            if h.residual_flexibility else "") + " to the rotor's")
        lines.append("  residual flexibility of the modes left out: "
                     + ("in series with each bearing" if h.residual_flexibility else "off"))
        lines.append("  motor reaction: " + (f"on the stator ({h.stator})" if h.motor_reaction
                                             else "off (the housing feels no motor torque)"))
        lines.append("  rigid-body modes: " + (
            f"on a {h.suspension_frequency_Hz:g} Hz suspension (damping ratio "
            f"{h.suspension_damping_ratio:g})" if h.suspension_frequency_Hz else "free"))
        left.append(f"the housing's FE model: only its modes file is used (computed with "
                    "FEniCSx only when missing or stale)")
    pk = scene.output.pickups
    if pk is not None:
        lines.append(f"pickups: {pk.kind}, facing {pk.gear}'s pinion and gear, "
                     f"{pk.sample_rate_Hz:g} Hz, noise {pk.noise_V:g} V on {pk.amplitude_V:g} V, "
                     f"into {pk.file}")
    if lay.torsion_only:
        left.append("torsion only: no axial, lateral or bending DOFs; bearings carry no torque "
                    "and are left out; Delta B = 0")
    if not scene.motor:
        left.append("no motor")
    if not scene.gears:
        left.append("no gear mesh")
    lines.append("left out:" if left else "left out: nothing")
    lines += [f"  {x}" for x in left]
    return "\n".join(lines)
