"""bench.md: the benchmark's figures as a table beside their targets.
"""
from __future__ import annotations

import platform
from pathlib import Path



def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def markdown(r: dict) -> str:
    g = r["grinder"]["recommended_dt"]
    vs, lin, acc = r["against_python"], r["linear_rotor"], r["accuracy"]
    ivp = acc["solve_ivp_at_same_accuracy"]
    py = vs["engines"]["python"]
    quick = "; QUICK: not a measurement" if r["quick"] else ""
    lines = [f"GEARS native engine benchmark ({r['machine']['cpu']}, {r['machine']['cores']} "
             f"cores; medians of {r['repeats']} runs{quick})",
             "", "| figure | value | target |", "|---|---|---|",
             f"| coupled grinder {r['grinder']['t_end_s']:g} s start-up at dt = "
             f"{r['grinder']['recommended_dt_s']:g} s ({r['grinder']['modes']} modes, "
             f"{g['n_dof']} DOF): wall time | {g['wall_s']:.2f} s ({g['loop_s']:.2f} s in the "
             f"time loop) | < 10 s |",
             f"| its cost per step | {g['us_per_step']:.2f} us, {g['iterations_per_step']:.2f} "
             f"iterations, {g['factorizations']} factorizations | |",
             f"| its peak memory (a process running only that; one that stops after one step) | "
             f"{g['maxrss_MB']:.0f} MB ({g['baseline_maxrss_MB']:.0f} MB; the recorded arrays "
             f"{g['recorded_MB']:.1f} MB) | |",
             f"| native / Python on the first {vs['window_s'] * 1e3:g} ms | "
             f"{vs['native_speedup_vs_python']:.1f}x ({py['us_per_step']:.0f} against "
             f"{vs['engines']['native']['us_per_step']:.2f} us/step; Python's 2 s run scaled "
             f"per step: {vs['python_estimated_full_run_s']:.0f} s) | >= 20x |",
             f"| native and Python results | largest signal difference "
             f"{vs['largest_signal_difference_over_peak']:.1e} of its peak; iterations "
             f"{'identical' if vs['iterations_identical'] else 'NOT identical'}; native-exact "
             f"{'bit for bit' if vs['native_exact_states_bit_identical'] else 'NOT bit-identical'}"
             f" ({vs['native_exact_speedup_vs_python']:.1f}x Python) | |",
             f"| linear rotor, {lin['dof']} DOF, constant speed | {lin['us_per_step']:.2f} "
             f"us/step ({lin['iterations_per_step']:.2f} iterations/step; Python "
             f"{lin['python_us_per_step']:.0f}) | <= 5 us |",
             f"| solve_ivp (DOP853, rtol {ivp['rtol']:g}) at the same 1 % peak force, "
             f"{acc['t_end_s'] * 1e3:g} ms of grinder-rigid | {r['speedup_vs_solve_ivp']:.0f}x "
             f"slower ({ivp['wall_s']:.2f} s against {acc['recommended']['wall_s'] * 1e3:.1f} ms)"
             " | |",
             f"| solve_ivp at the same S error ({acc['at_equal_S_error']['err_S_over_B0']:.1e} "
             f"B0: rtol {acc['at_equal_S_error']['solve_ivp_rtol']:g}; native interpolated "
             f"along its dt ladder) | {acc['at_equal_S_error']['speedup']:.0f}x slower "
             f"({acc['at_equal_S_error']['solve_ivp_wall_s']:.2f} s against "
             f"{acc['at_equal_S_error']['native_wall_s'] * 1e3:.1f} ms) | |"]
    if "sweep" in r:
        from coupling.bench.sweep import markdown_row
        lines.append(markdown_row(r["sweep"]))
    if "scene_dt" in r["grinder"]:
        s = r["grinder"]["scene_dt"]
        lines.insert(6, f"| the same at the scene's dt = {r['grinder']['scene_dt_s']:g} s | "
                        f"{s['wall_s']:.2f} s, {s['us_per_step']:.2f} us/step | |")
    lines += ["", f"Accuracy ladder ({acc['note']}; {acc['t_end_s'] * 1e3:g} ms; reference "
              f"{acc['reference']['method']} at rtol {acc['reference']['rtol']:g}, which a "
              f"native run at dt = {acc['reference']['fine_native_dt_s']:.3g} s matches to "
              f"{acc['reference']['fine_native_err_S_over_B0']:.1e} B0 in S and "
              f"{acc['reference']['fine_native_err_peak_rel']:.1e} in the peak force):", "",
              "| method | dt or rtol | S error / B0 | peak force error | wall [s] |",
              "|---|---|---|---|---|"]
    for row in acc["native"]:
        mark = " (recommended)" if row["dt_s"] == acc["recommended_dt_s"] else ""
        lines.append(f"| native Newmark | {row['dt_s']:.3g} s{mark} | {row['err_S_over_B0']:.2e} | "
                     f"{row['err_peak_force_rel']:.2e} | {row['wall_s']:.4f} |")
    for row in acc["solve_ivp"]:
        lines.append(f"| solve_ivp DOP853 | {row['rtol']:g} | {row['err_S_over_B0']:.2e} | "
                     f"{row['err_peak_force_rel']:.2e} | {row['wall_s']:.2f} |")
    if "schemes" in r:
        sch = r["schemes"]
        lines += ["", f"Every scheme and every coupling strategy on the same start-up "
                  f"({sch['t_end_s']:g} s at dt = {sch['dt_s']:g} s, native engine; the "
                  "schemes with the condensed housing, the exchanges with newmark):", "",
                  "| scheme / coupling | wall [s] | us/step | cost / newmark (target) | "
                  "iterations/step | located events/step | exchanges/step |",
                  "|---|---|---|---|---|---|---|"]
        for name, row in sch["runs"].items():
            if row.get("status", "ok") != "ok":
                why = row["message"]       # the innermost reason, without the halvings
                why = why[why.find("the rotor-housing"):] if "the rotor-housing" in why else why
                lines.append(f"| {name} | stopped at t = {row['t_stop_s']:.3g} s | | | | | "
                             f"{why} |")
                continue
            target = row["target_cost_vs_newmark"]
            exchanges = row.get("exchanges_per_step")
            lines.append(f"| {name} | {row['wall_s']:.2f} | {row['us_per_step']:.2f} | "
                         f"{row['cost_vs_newmark']:.2f}"
                         + (f" (<= {target:g})" if target is not None else "") +
                         f" | {row['iterations_per_step']:.2f} | {row['events_per_step']:.4f} | "
                         + (f"{exchanges:.2f}" if exchanges else "-") + " |")
    if "mesh_stiffness" in r:
        ms = r["mesh_stiffness"]
        c, v = ms["runs"]["constant"], ms["runs"]["contact-ratio"]
        lines += ["", f"The mesh stiffness along the mesh cycle (the same start-up, "
                  f"{ms['t_end_s']:g} s at dt = {ms['dt_s']:g} s, newmark, native):", "",
                  "| mesh stiffness | wall [s] | us/step | iterations/step | cost (bound) |",
                  "|---|---|---|---|---|",
                  f"| constant (the paper's) | {c['wall_s']:.2f} | {c['us_per_step']:.2f} | "
                  f"{c['iterations_per_step']:.2f} | 1 |",
                  f"| contact ratio (grinder-whine's) | {v['wall_s']:.2f} | "
                  f"{v['us_per_step']:.2f} | {v['iterations_per_step']:.2f} | "
                  f"{ms['cost_ratio']:.3f} (<= {ms['target']:g}) |"]
    sc = r["scaling"]
    lines += ["", f"Cost per step against the model's size ({sc['window_s'] * 1e3:g} ms from "
              f"rest at dt = {sc['dt_s']:g} s):", "",
              "| model | DOF | Woodbury [us/step] | dense LU [us/step] | iterations/step |",
              "|---|---|---|---|---|"]
    for row in sc["beam_elements"]:
        lines.append(f"| grinder-rigid, {row['beam_elements']} armature beam elements | "
                     f"{row['dof']} | {row['woodbury_us_per_step']:.2f} | "
                     f"{row['dense_us_per_step']:.2f} | {row['iterations_per_step']:.2f} |")
    for row in sc["housing_modes"]:
        lines.append(f"| grinder, {row['modes']} synthetic housing modes | {row['dof']} | "
                     f"{row['woodbury_us_per_step']:.2f} | {row['dense_us_per_step']:.2f} | "
                     f"{row['iterations_per_step']:.2f} |")
    return "\n".join(lines)
