"""The run: a plan handed to the kernel, its recording and its statistics (see
rotor/native/__init__.py)."""
from __future__ import annotations

import ctypes
import time
from dataclasses import dataclass

import numpy as np

from ..integrators.base import (ENERGY_GAIN_LIMIT, IntegrationError, RunStats, initial_state,
                                non_finite_energy, non_finite_state, step_failed, unstable)
from .. import stop
from ..integrators.newton import diverged, no_convergence, no_regime
from ..sampling import max_samples, recorder_calls, step_grid
from ..partition import interface_failure
from .library import (ABI_VERSION, COUPLING_CODES, EVENT_STATS, SCHEME_CODES, GkSpec, GkStatus,
                      NativeUnsupported, load)


@dataclass
class Recording:
    """What the kernel recorded: ``columns`` (signal name -> 1D array, as the Recorder's)
    and ``states`` ({"time_s", "q"} every state interval, or empty)."""

    columns: dict
    states: dict


def _ptr(a):
    return a.ctypes.data if a is not None else None


# The spec's pointer fields that point at the plan's arrays of the same names (absent:
# NULL, such as the Woodbury solver's base when the dense solver runs).
_PLAN_ARRAYS = ("m_ptr", "m_col", "m_val", "ck_ptr", "ck_col", "c_val", "k_val", "rs_ptr",
                "rs_col", "rsc_val", "rsk_val", "group", "row_ptr", "row_idx", "row_val",
                "ipool", "dpool", "records", "nl_at", "sig_at", "b_perm", "b_ptr", "b_col",
                "bk_val", "bc_val", "bm_val", "perm_i", "perm_d", "dense_m", "dense_c",
                "dense_k", "dense_am", "dense_ac", "dense_ak", "dense_rows", "hb_m", "hb_c",
                "hb_k", "h_kx", "h_cx", "seat_s", "housing_dofs")


@dataclass
class _Output:
    """The buffers the kernel records into: each signal's samples in one contiguous row
    of ``signals``, the states' times and q."""

    signals: np.ndarray
    state_t: np.ndarray
    state_q: np.ndarray
    sig_cap: int
    state_cap: int


def _run(plan, t_end, dt, max_halvings, sample_interval, state_interval, q0, v0, t0,
         progress, progress_every_s):
    lib = load()
    model = plan.model
    if q0 is None or v0 is None:
        q0, v0 = model.initial_state()
    s0 = initial_state(model, t0, q0, v0)
    # integrate's grid: n_steps of dt from t0, then one of last_h to t_end if it is not a
    # round-off remainder
    n_steps, last_h = step_grid(t_end, dt, t0)
    n_calls = recorder_calls(t_end, dt, t0)
    out = _output(len(plan.names), model.n, n_calls, t_end - t0, sample_interval,
                  state_interval, t_end)
    init = {k: np.ascontiguousarray(x, float) for k, x in
            (("q0", s0.q), ("v0", s0.v), ("a0", s0.a), ("fn0", s0.f_n))}
    spec = GkSpec(abi_version=ABI_VERSION, n=model.n,
                  n_groups=int(plan.arrays["group"].max()) + 1,
                  n_rows=len(plan.arrays["row_ptr"]) - 1,
                  records_size=plan.arrays["records"].size, n_nl=plan.n_nl,
                  n_sig_ops=plan.n_sig_ops, n_signals=len(plan.names),
                  scheme=SCHEME_CODES[plan.scheme], beta=plan.beta, gamma=plan.gamma,
                  rho_inf=plan.rho_inf, rtol=plan.rtol, max_iterations=plan.max_iterations,
                  max_halvings=int(max_halvings), energy_gain_limit=float(ENERGY_GAIN_LIMIT),
                  event_max=int(plan.events["max_events"]),
                  event_samples=int(plan.events["samples"]),
                  event_min_substep=float(plan.events["min_substep"]),
                  event_xtol=float(plan.events["xtol"]),
                  t0=float(t0), dt=float(dt), t_end=float(t_end), last_h=float(last_h),
                  n_steps=n_steps, sample_interval=float(sample_interval),
                  state_interval=float(state_interval), sig_cap=out.sig_cap,
                  state_cap=out.state_cap, sig_out=_ptr(out.signals),
                  state_t_out=_ptr(out.state_t), state_q_out=_ptr(out.state_q),
                  solver=1 if plan.solver == "woodbury" else 0, n_perm=plan.n_perm,
                  cache_limit=256, exact=int(plan.solver == "exact"),
                  coupling=COUPLING_CODES.get(plan.coupling, 0), **plan.interface,
                  **{k: _ptr(a) for k, a in init.items()})
    for name in _PLAN_ARRAYS:
        setattr(spec, name, _ptr(plan.arrays.get(name)))
    status, stats, stopped = _drive(lib, spec, progress, progress_every_s)
    if stopped is not None:
        # The results up to the last completed step, as the Python loop leaves them.
        recording, stats = _recording(plan, status, stats, out)
        stats.status, stats.message = "interrupted", str(stopped)
        stopped.stats, stopped.recording = stats, recording
        raise stopped
    return _result(plan, status, stats, out)


def _output(n_signals: int, n: int, n_calls: int, span: float, sample_interval: float,
            state_interval: float, t_end: float) -> _Output:
    sig_cap = max_samples(n_calls, span, sample_interval, t_end)
    state_cap = max_samples(n_calls, span, state_interval, t_end) if state_interval > 0 else 0
    return _Output(np.zeros((n_signals, sig_cap)), np.zeros(max(state_cap, 1)),
                   np.zeros((max(state_cap, 1), n)), sig_cap, state_cap)


def _drive(lib, spec: GkSpec, progress, progress_every_s: float):
    """Create the kernel's run and advance it in wall-time budgets, reporting progress
    and looking for a stop request (rotor.stop) between them; (the last status, the
    statistics, the Interrupted to raise or None). The kernel returns after the step in
    progress when its budget (at most 0.5 s) is spent, so a stop waits at most that."""
    err = ctypes.create_string_buffer(512)
    handle = lib.gk_create(ctypes.byref(spec), err, len(err))
    if not handle:
        raise NativeUnsupported(f"the native kernel refused the model: {err.value.decode()}")
    status = GkStatus()
    stats = RunStats()
    wall0 = last_report = time.perf_counter()
    budget = max(0.05, min(progress_every_s, 0.5))
    stopped = None
    try:
        while True:
            state = lib.gk_run(handle, budget, ctypes.byref(status))
            _fill_stats(stats, status)
            if state != 0:
                break
            try:
                stop.check(status.t)
            except stop.Interrupted as exc:
                stopped = exc
                break
            now = time.perf_counter()
            if progress is not None and now - last_report > progress_every_s:
                last_report = now
                progress(status.t, stats)
    finally:
        stats.wall_time_s = time.perf_counter() - wall0
        lib.gk_destroy(handle)
    if status.state == 3:
        raise RuntimeError("the native kernel failed internally")
    return status, stats, stopped


def _result(plan, status: GkStatus, stats: RunStats, out: _Output):
    """(the Recording, the statistics), or the IntegrationError of a run that stopped with
    both attached."""
    recording, stats = _recording(plan, status, stats, out)
    if status.state == 2:
        exc = _failure(status, plan.name, plan.max_iterations)
        stats.status, stats.message = "failed", str(exc)
        exc.stats = stats
        exc.recording = recording
        raise exc
    return recording, stats


def _recording(plan, status: GkStatus, stats: RunStats, out: _Output):
    """(the Recording of what the kernel wrote so far, the statistics)."""
    ns, nq = int(status.n_samples), int(status.n_states)
    # Views of the kernel's buffers (no copies: the recording is the only memory a long run
    # grows by).
    columns = {name: out.signals[j, :ns] for j, name in enumerate(plan.names)}
    states = {} if nq == 0 else {"time_s": out.state_t[:nq], "q": out.state_q[:nq]}
    recording = Recording(columns, states)
    if plan.scheme == "newmark-events":
        # EventNewmarkStepper.extra_stats, as integrate() merges them into the run's
        stats.extra.update({name: int(getattr(status, name)) for name in EVENT_STATS})
    if plan.coupling:
        # PartitionedStepper.extra_stats
        stats.extra.update({
            "coupling": plan.coupling,
            "mean_interface_iterations_per_step":
                int(status.interface_exchanges) / max(int(status.interface_steps), 1),
            "max_interface_iterations_per_step": int(status.interface_max)})
    stats.extra["native_linear_solver"] = plan.solver
    if status.dense_fallbacks:
        stats.extra["native_dense_fallbacks"] = int(status.dense_fallbacks)
    return recording, stats


def _fill_stats(stats: RunStats, st: GkStatus) -> None:
    stats.steps = int(st.steps)
    stats.iterations = int(st.iterations)
    stats.halvings = int(st.halvings)
    stats.factorizations = int(st.factorizations)
    stats.max_iterations = int(st.max_iterations)
    stats.energy_residual_J = float(st.energy_residual_J)
    stats.energy_residual_max_J = float(st.energy_residual_max_J)
    stats.energy_scale_J = float(st.energy_scale_J)
    stats.t_end = float(st.t)


# The Newton core's labels of the schemes' (sub-)steps (the Equations' label: newmark.py,
# generalized_alpha.py, bathe.py, events.py: its held sub-steps and its plain rest of a
# step), by gk_status.why_substep (enum gk_substep).
_LABELS = {("newmark", 0): "newmark: ", ("generalized-alpha", 0): "generalized-alpha: ",
           ("bathe", 1): "bathe, trapezoidal sub-step: ",
           ("bathe", 2): "bathe, backward-Euler sub-step: ",
           ("newmark-events", 0): "newmark-events: ",
           ("newmark-events", 3): "newmark-events, held states: ",
           **{(f"newmark/{c}", 4): f"newmark/{c}, the rotor with the seats held: "
              for c in COUPLING_CODES}}


def _failure(st: GkStatus, scheme: str, max_iterations: int) -> IntegrationError:
    """The IntegrationError integrate() raises for the same failure, word for word (the
    messages of rotor.integrators.base and .newton)."""
    if st.fail_kind == 2:
        return non_finite_state(st.fail_t)
    if st.fail_kind == 3:
        return non_finite_energy(st.fail_t)
    if st.fail_kind == 4:
        return unstable(st.fail_t, st.fail_E, st.fail_gain, scheme)
    if st.why_kind == 5:
        why = interface_failure(st.why_t1, st.why_dt, scheme.split("/", 1)[1],
                                st.why_first_m, st.why_last_m, int(st.why_exchanges))
        return step_failed(st.fail_t, st.fail_dt, st.fail_depth, why)
    label = _LABELS[scheme, int(st.why_substep)]
    if st.why_kind == 1:
        why = diverged(label, "non-finite unbalanced force", st.why_t1, st.why_dt)
    elif st.why_kind == 3:
        why = diverged(label, "non-finite Newton iterate", st.why_t1, st.why_dt)
    elif st.why_kind == 4:
        why = no_regime(label, st.why_t1, st.why_dt, st.why_load, st.why_hi)
    else:
        why = no_convergence(label, max_iterations, st.why_t1, st.why_dt)
    return step_failed(st.fail_t, st.fail_dt, st.fail_depth, why)
