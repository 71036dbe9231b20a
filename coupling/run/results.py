"""Results of a run: recording, the HDF5 file and the JSON summary.

``result.h5`` holds one dataset per signal at its root (``time_s``, ``<gear>_S_m``,
``<gear>_impact_force_N``, ``speed_<shaft>_rad_per_s``, ``bearing_<name>_axial_N``, ...),
each with a ``unit`` attribute; the unit is also the name's suffix. Any HDF5 tool opens it.

For the ParaView export of a run (coupling.run.paraview) the file may also hold:

- group ``state``: ``time_s`` (n,) and ``q`` (n, n_dof), the whole displacement vector
  every ``output.state_interval_s`` [m, rad; modal coordinates in m sqrt(kg)], and
  ``dof_names`` (n_dof,), also the attribute ``dof_names`` of ``q`` when it fits in an
  HDF5 attribute (about 4000 names);
- group ``shafts/<name>``: ``points_m`` (N, 3), the shaft's beam nodes in global
  coordinates [m], and ``translation_dofs`` (N, 3), the indices in ``q`` of each node's
  translations u, v, w along the shaft's frame axes (-1 where absent: torsion-only
  models), with the attribute ``frame`` (3, 3), the rows e1 (axis), e2, e3 in global
  coordinates. A node's global displacement is ``q[translation_dofs] @ frame``; for a
  shaft along +x the frame is the identity and u, v, w are the global x, y, z.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coupling.run.files import write_json, written
from rotor.sampling import due

UNITS = (("_rad_per_s2", "rad/s^2"), ("_rad_per_s", "rad/s"), ("_m_per_s2", "m/s^2"),
         ("_m_per_s", "m/s"), ("_Nm", "N m"), ("_N", "N"), ("_m", "m"), ("_rad", "rad"),
         ("_s", "s"), ("_J", "J"))


def unit_of(name: str) -> str:
    for suffix, unit in UNITS:
        if name.endswith(suffix):
            return unit
    return "1"


@dataclass
class Result:
    """Recorded signals (name -> 1D array over ``time_s``) and run metadata.

    ``states``: ``{"time_s": (n,), "q": (n, n_dof)}`` stored every state interval, or
    empty. ``layout``: plain data the export needs (:func:`layout_description`), or empty.
    ``modes``: the ModesData of the run's housing, or None; in memory only, not written.
    """

    signals: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)
    states: dict = field(default_factory=dict)
    layout: dict = field(default_factory=dict)
    modes: object = field(default=None, repr=False, compare=False)

    @property
    def t(self) -> np.ndarray:
        return self.signals["time_s"]

    def gear_names(self) -> list[str]:
        return [k[:-4] for k in self.signals if k.endswith("_S_m")]


def layout_description(layout) -> dict:
    """What the export needs of a model's DOF map, as plain data: ``dof_names``, and per
    shaft its beam nodes ``points_m`` (N, 3) [m, global], ``translation_dofs`` (N, 3) (the
    indices of u, v, w along the shaft's frame, -1 in a torsion-only model) and ``frame``
    (3, 3) (rows e1, e2, e3, global)."""
    shafts = {}
    for name, shaft in layout.shafts.items():
        d = layout.dofs[name]
        points = np.array([shaft.point(s) for s in d.beam_x], float).reshape(-1, 3)
        dofs = np.full((len(d.beam_x), 3), -1, dtype=np.int64)
        if not layout.torsion_only and d.beam0 >= 0:
            dofs[:] = [[layout.beam_dof(name, i, k) for k in range(3)]
                       for i in range(len(d.beam_x))]
        shafts[name] = {"points_m": points, "translation_dofs": dofs,
                        "frame": np.array(shaft.frame, float)}
    return {"dof_names": list(layout.names), "shafts": shafts}


class Recorder:
    """The integrator's output callback: samples the model's signals and, for the ParaView
    export, its whole displacement vector.

    Parameters
    ----------
    model : RotorModel
    interval : float
        Sampling interval [s]; 0 records every step.
    probes : list of (name, row, quantity)
        Extra signals: ``row @ q`` (or v, a) recorded as ``name``.
    state_interval : float
        Interval [s] at which q is stored (first at the initial state); 0 stores none.
    """

    def __init__(self, model, interval: float = 0.0, probes=(), state_interval: float = 0.0):
        self.model, self.interval, self.probes = model, interval, list(probes)
        self.state_interval = state_interval
        self.columns: dict[str, list] = {}
        self._next = 0.0
        self._next_state = 0.0
        self._state_t: list[float] = []
        self._state_q: list[np.ndarray] = []

    def __call__(self, s, info):
        if self.state_interval > 0.0 and due(s.t, self._next_state):
            self._next_state = s.t + self.state_interval
            self._state_t.append(s.t)
            self._state_q.append(np.array(s.q, float))
        if self.interval > 0.0 and not due(s.t, self._next):
            return
        self._next = s.t + self.interval
        row = {"time_s": s.t}
        for name, speed in self.model.shaft_speeds(s.v).items():
            row[f"speed_{name}_rad_per_s"] = speed
        row.update(self.model.signals(s.t, s.q, s.v, s.a))
        for name, w, quantity in self.probes:
            row[name] = float(w @ {"displacement": s.q, "velocity": s.v,
                                   "acceleration": s.a}[quantity])
        row["iterations"] = float(info.iterations if info else 0)
        if not self.columns:
            self.columns = {k: [] for k in row}
        for k, value in row.items():
            self.columns[k].append(value)

    def result(self, meta=None) -> Result:
        states = {}
        if self._state_t:
            states = {"time_s": np.asarray(self._state_t, float),
                      "q": np.array(self._state_q, float)}
        return Result({k: np.asarray(v, float) for k, v in self.columns.items()}, meta or {},
                      states=states, layout=layout_description(self.model.layout))


def write_h5(result: Result, path: Path) -> None:
    with written(path) as tmp:
        _write_h5(result, tmp)


def _write_h5(result: Result, path: Path) -> None:
    import h5py

    with h5py.File(path, "w") as f:
        for name, data in result.signals.items():
            ds = f.create_dataset(name, data=data, compression="gzip", compression_opts=4)
            ds.attrs["unit"] = unit_of(name)
        for k, v in result.meta.items():
            if isinstance(v, (str, int, float, bool)):
                f.attrs[k] = v
        if result.states:
            g = f.create_group("state")
            g.create_dataset("time_s", data=result.states["time_s"]).attrs["unit"] = "s"
            q = g.create_dataset("q", data=result.states["q"], compression="gzip",
                                 compression_opts=4)
            names = np.array(result.layout.get("dof_names", []), dtype=h5py.string_dtype())
            g.create_dataset("dof_names", data=names)
            try:
                q.attrs["dof_names"] = names
            except RuntimeError:     # beyond HDF5's 64 kB attribute header: the dataset only
                pass
            q.attrs["unit"] = "m, rad (per DOF); modal coordinates m sqrt(kg)"
        for name, shaft in result.layout.get("shafts", {}).items():
            g = f.create_group(f"shafts/{name}")
            g.create_dataset("points_m", data=shaft["points_m"]).attrs["unit"] = "m"
            dofs = g.create_dataset("translation_dofs", data=shaft["translation_dofs"])
            dofs.attrs["axes"] = "node, shaft frame direction (u, v, w); -1: no such DOF"
            g.attrs["frame"] = shaft["frame"]


def read_h5(path: Path) -> Result:
    import h5py

    with h5py.File(path, "r") as f:
        signals = {k: f[k][()] for k in f.keys() if isinstance(f[k], h5py.Dataset)}
        meta = dict(f.attrs)
        states, layout = {}, {}
        if "state" in f:
            q = f["state/q"]
            states = {"time_s": f["state/time_s"][()], "q": q[()]}
            names = f["state/dof_names"][()] if "dof_names" in f["state"] \
                else q.attrs.get("dof_names", [])
            layout["dof_names"] = [n.decode() if isinstance(n, bytes) else str(n)
                                   for n in names]
        if "shafts" in f:
            layout["shafts"] = {
                name: {"points_m": g["points_m"][()],
                       "translation_dofs": g["translation_dofs"][()],
                       "frame": np.asarray(g.attrs.get("frame", np.eye(3)), float)}
                for name, g in f["shafts"].items()}
    return Result(signals, meta, states=states, layout=layout)


def contact_pattern(t: np.ndarray, force: np.ndarray) -> dict:
    """Counts of forward and reverse impacts (contact onsets) and the time in contact."""
    state = np.sign(force)
    onsets_f = int(np.sum((state[1:] > 0) & (state[:-1] <= 0)))
    onsets_r = int(np.sum((state[1:] < 0) & (state[:-1] >= 0)))
    dt = np.diff(t)
    in_contact = float(np.sum(dt[state[1:] != 0]) / (t[-1] - t[0])) if len(t) > 1 else 0.0
    return {"forward_impacts": onsets_f, "reverse_impacts": onsets_r,
            "contact_time_fraction": in_contact}


def housing_lateral_accel(result: Result) -> dict:
    """sensor -> |(a_y, a_z)| [m/s^2] over time, for each recorded housing sensor."""
    out = {}
    for k in result.signals:
        if k.startswith("housing_") and k.endswith("_accel_y_m_per_s2"):
            sensor = k[len("housing_"):-len("_accel_y_m_per_s2")]
            ay = result.signals[k]
            az = result.signals[f"housing_{sensor}_accel_z_m_per_s2"]
            out[sensor] = np.hypot(ay, az)
    return out


def summarize(result: Result, stats, steady_window_s: float = 0.5) -> dict:
    """Key figures of a run, for summary.json. "steady" figures are over the last
    ``steady_window_s`` seconds of the run (the whole run when it is shorter)."""
    t = result.t
    out = {"status": stats.status, "message": stats.message, "t_end_s": float(stats.t_end),
           "steps": stats.steps, "mean_iterations_per_step": stats.mean_iterations,
           "max_iterations_per_step": stats.max_iterations, "halvings": stats.halvings,
           "factorizations": stats.factorizations, "wall_time_s": stats.wall_time_s,
           "energy_residual": stats.energy_residual,
           "energy_residual_max_J": stats.energy_residual_max_J,
           "energy_residual_end_J": stats.energy_residual_J,
           "steady_window_s": steady_window_s}
    if len(t) == 0:
        return out
    steady = t >= t[-1] - steady_window_s
    # A run that stopped (failed or interrupted) before a whole steady window has no
    # steady state to report: its "steady" figures would be the start-up's.
    no_steady = stats.status != "ok" and t[-1] - t[0] < steady_window_s
    if no_steady:
        out["steady_note"] = (f"the run stopped at t = {t[-1]:.6g} s, within its first "
                              f"steady window ({steady_window_s:g} s): no steady figures")
    for name in result.gear_names():
        f = result.signals[f"{name}_impact_force_N"]
        pattern = contact_pattern(t, f)
        prefix = "" if len(result.gear_names()) == 1 else f"{name}_"
        out[f"{prefix}peak_impact_force_N"] = float(np.max(np.abs(f)))
        out[f"{prefix}steady_impact_force_N"] = float(np.max(np.abs(f[steady])))
        out[f"{prefix}contact_time_fraction"] = pattern["contact_time_fraction"]
        out[f"{prefix}forward_impacts"] = pattern["forward_impacts"]
        out[f"{prefix}reverse_impacts"] = pattern["reverse_impacts"]
        steady_pattern = contact_pattern(t[steady], f[steady])
        out[f"{prefix}steady_forward_impacts"] = steady_pattern["forward_impacts"]
        out[f"{prefix}steady_reverse_impacts"] = steady_pattern["reverse_impacts"]
        out[f"{prefix}steady_contact_time_fraction"] = steady_pattern["contact_time_fraction"]
        out[f"{prefix}max_abs_S_m"] = float(np.max(np.abs(result.signals[f"{name}_S_m"])))
    lateral = housing_lateral_accel(result)
    if lateral:
        # The largest lateral (y, z: across the armature, docs/grinder.md) acceleration magnitude
        # at any sensor in the steady window, and each sensor's components.
        out["max_housing_accel_mps2"] = max(float(np.max(a[steady])) for a in lateral.values())
        for sensor in lateral:
            for d in "yz":
                a = result.signals[f"housing_{sensor}_accel_{d}_m_per_s2"]
                out[f"max_housing_{sensor}_accel_{d}_mps2"] = float(np.max(np.abs(a[steady])))
    for k, v in result.signals.items():
        if k.startswith("speed_"):
            out[f"final_{k}"] = float(v[-1])
    whine = [g for g in result.gear_names() if f"{g}_dte_m" in result.signals]
    if whine and not no_steady:
        # the whine lines: each varying mesh's orders in its force, DTE and the housing
        from coupling.run.spectra import mesh_orders_summary
        out["mesh_orders"] = mesh_orders_summary(result, whine, steady_window_s)
    if no_steady:
        out.update({k: None for k in out if "steady_" in k and k not in
                    ("steady_window_s", "steady_note")})
        out.update({k: None for k in out if k.startswith("max_housing_")})
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in out.items()}


def write_summary(summary: dict, path: Path) -> None:
    write_json(summary, Path(path))
