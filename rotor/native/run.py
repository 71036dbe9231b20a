"""The run: a plan handed to the kernel, its recording and its statistics (see
rotor/native/__init__.py)."""
from __future__ import annotations

import ctypes
import math
import time
from dataclasses import dataclass

import numpy as np

from ..integrators.base import ENERGY_GAIN_LIMIT, IntegrationError, RunStats, initial_state
from .library import ABI_VERSION, GkSpec, GkStatus, NativeUnsupported, load


@dataclass
class Recording:
    """What the kernel recorded: ``columns`` (signal name -> 1D array, as the Recorder's)
    and ``states`` ({"time_s", "q"} every state interval, or empty)."""

    columns: dict
    states: dict


def _capacity(n_calls: int, span: float, interval: float, t_end: float) -> int:
    """Most samples a run of n_calls recorder calls can take at ``interval`` [s]: samples
    are at least interval - 1e-12 max(1, t) apart (coupling.results._due)."""
    if interval <= 0.0:
        return n_calls
    gap = interval - 1e-12 * max(1.0, abs(t_end))
    if gap <= 0.0:
        return n_calls
    return int(min(n_calls, math.floor(span / gap) + 2))


def _ptr(a):
    return a.ctypes.data if a is not None else None


def _run(plan, t_end, dt, max_halvings, sample_interval, state_interval, q0, v0, t0,
         progress, progress_every_s):
    lib = load()
    model = plan.model
    n = model.n
    if q0 is None or v0 is None:
        q0, v0 = model.initial_state()
    s0 = initial_state(model, t0, q0, v0)
    n_steps = int(math.floor((t_end - t0) / dt * (1 + 1e-12)))
    last_h = t_end - (t0 + n_steps * dt)
    last_h = last_h if last_h > 1e-9 * dt else 0.0
    n_calls = n_steps + (1 if last_h > 0 else 0) + 1
    span = t_end - t0
    sig_cap = _capacity(n_calls, span, sample_interval, t_end)
    state_cap = _capacity(n_calls, span, state_interval, t_end) if state_interval > 0 else 0
    n_sig = len(plan.names)
    sig_out = np.zeros((n_sig, sig_cap))      # one contiguous row per signal
    state_t = np.zeros(max(state_cap, 1))
    state_q = np.zeros((max(state_cap, 1), n))
    A = plan.arrays
    init = {k: np.ascontiguousarray(x, float) for k, x in
            (("q0", s0.q), ("v0", s0.v), ("a0", s0.a), ("fn0", s0.f_n))}
    spec = GkSpec(abi_version=ABI_VERSION, n=n,
                  m_ptr=_ptr(A["m_ptr"]), m_col=_ptr(A["m_col"]), m_val=_ptr(A["m_val"]),
                  ck_ptr=_ptr(A["ck_ptr"]), ck_col=_ptr(A["ck_col"]),
                  c_val=_ptr(A["c_val"]), k_val=_ptr(A["k_val"]),
                  rs_ptr=_ptr(A["rs_ptr"]), rs_col=_ptr(A["rs_col"]),
                  rsc_val=_ptr(A["rsc_val"]), rsk_val=_ptr(A["rsk_val"]),
                  n_groups=int(A["group"].max()) + 1, group=_ptr(A["group"]),
                  n_rows=len(A["row_ptr"]) - 1, row_ptr=_ptr(A["row_ptr"]),
                  row_idx=_ptr(A["row_idx"]), row_val=_ptr(A["row_val"]),
                  ipool=_ptr(A["ipool"]), dpool=_ptr(A["dpool"]),
                  records=_ptr(A["records"]), records_size=A["records"].size,
                  n_nl=plan.n_nl, nl_at=_ptr(A["nl_at"]),
                  n_sig_ops=plan.n_sig_ops, sig_at=_ptr(A["sig_at"]),
                  n_signals=n_sig, beta=plan.beta, gamma=plan.gamma, rtol=plan.rtol,
                  max_iterations=plan.max_iterations, max_halvings=int(max_halvings),
                  energy_gain_limit=float(ENERGY_GAIN_LIMIT),
                  t0=float(t0), dt=float(dt), t_end=float(t_end), last_h=float(last_h),
                  n_steps=n_steps, q0=_ptr(init["q0"]), v0=_ptr(init["v0"]),
                  a0=_ptr(init["a0"]), fn0=_ptr(init["fn0"]),
                  sample_interval=float(sample_interval), state_interval=float(state_interval),
                  sig_cap=sig_cap, state_cap=state_cap, sig_out=_ptr(sig_out),
                  state_t_out=_ptr(state_t), state_q_out=_ptr(state_q),
                  solver=1 if plan.solver == "woodbury" else 0,
                  b_perm=_ptr(A.get("b_perm")),
                  b_ptr=_ptr(A.get("b_ptr")), b_col=_ptr(A.get("b_col")),
                  bk_val=_ptr(A.get("bk_val")), bc_val=_ptr(A.get("bc_val")),
                  bm_val=_ptr(A.get("bm_val")), n_perm=plan.n_perm,
                  perm_i=_ptr(A.get("perm_i")), perm_d=_ptr(A.get("perm_d")),
                  cache_limit=256, exact=int(plan.solver == "exact"),
                  dense_m=_ptr(A.get("dense_m")), dense_c=_ptr(A.get("dense_c")),
                  dense_k=_ptr(A.get("dense_k")), dense_am=_ptr(A.get("dense_am")),
                  dense_ac=_ptr(A.get("dense_ac")), dense_ak=_ptr(A.get("dense_ak")),
                  dense_rows=_ptr(A.get("dense_rows")))
    err = ctypes.create_string_buffer(512)
    handle = lib.gk_create(ctypes.byref(spec), err, len(err))
    if not handle:
        raise NativeUnsupported(f"the native kernel refused the model: {err.value.decode()}")
    status = GkStatus()
    stats = RunStats()
    wall0 = last_report = time.perf_counter()
    budget = max(0.05, min(progress_every_s, 0.5))
    try:
        while True:
            state = lib.gk_run(handle, budget, ctypes.byref(status))
            _fill_stats(stats, status)
            if state != 0:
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
    ns, nq = int(status.n_samples), int(status.n_states)
    # Views of the kernel's buffers (no copies: the recording is the only memory a long run
    # grows by).
    columns = {name: sig_out[j, :ns] for j, name in enumerate(plan.names)}
    states = {} if nq == 0 else {"time_s": state_t[:nq], "q": state_q[:nq]}
    recording = Recording(columns, states)
    stats.extra["native_linear_solver"] = plan.solver
    if status.dense_fallbacks:
        stats.extra["native_dense_fallbacks"] = int(status.dense_fallbacks)
    if status.state == 2:
        exc = _failure(status, plan.max_iterations)
        stats.status, stats.message = "failed", str(exc)
        exc.stats = stats
        exc.recording = recording
        raise exc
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


def _failure(st: GkStatus, max_iterations: int) -> IntegrationError:
    """The IntegrationError integrate() raises for the same failure, word for word."""
    if st.fail_kind == 2:
        return IntegrationError(f"non-finite state at t = {st.fail_t:.6g} s", st.fail_t)
    if st.fail_kind == 3:
        return IntegrationError(f"non-finite energy at t = {st.fail_t:.6g} s (an element's "
                                "force or potential overflowed)", st.fail_t)
    if st.fail_kind == 4:
        return IntegrationError(
            f"numerically unstable at t = {st.fail_t:.6g} s: the mechanical energy "
            f"({st.fail_E:.3g} J) is {st.fail_gain:.3g} times what the initial state "
            "and the work put in can supply; the scheme is making energy (a stiff "
            "switch stepped over: use newmark-events or bathe, or a smaller dt)", st.fail_t)
    if st.why_kind == 1:
        why = f"non-finite unbalanced force at t = {st.why_t1:.9g} s"
    else:
        why = (f"no convergence in {max_iterations} iterations at "
               f"t = {st.why_t1:.9g} s (dt = {st.why_dt:.3g} s)")
    depth = st.fail_depth
    tried = (f"even at dt = {st.fail_dt:.3g} s after {depth} halvings" if depth
             else f"at dt = {st.fail_dt:.3g} s (halving is off)")
    return IntegrationError(f"the step from t = {st.fail_t:.9g} s did not converge {tried}: "
                            f"{why}", st.fail_t)

