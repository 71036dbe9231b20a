"""The plan: a built RotorModel serialised into the arrays and records the kernel reads
(see rotor/native/__init__.py).

Every nonlinear element and every reporter declares its own records through a
:class:`~rotor.native.records.KernelRecords` (its class's ``kernel_record`` or
``kernel_signals``, rotor/elements.py ``Nonlinear``); the plan adds the shaft speeds, the
probes, the time and the iteration count, the matrices and the linear solver's split.
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from ..elements import Bearing
from ..integrators.events import EventNewmarkStepper
from ..integrators.generalized_alpha import alpha_parameters
from ..integrators.newton import dof_groups
from ..partition import partition
from .library import COUPLING_CODES, SCHEME_CODES, NativeUnsupported, load
from .records import QUANTITIES, KernelRecords, _csr
from .run import _run


@dataclass
class Plan:
    """A model serialised for the kernel; ``run`` integrates it."""

    model: object
    arrays: dict
    names: list
    n_nl: int
    n_sig_ops: int
    solver: str
    n_perm: int
    scheme: str          # a name of rotor.integrators.SCHEMES that the kernel runs
    beta: float          # the scheme's Newmark parameters (generalized-alpha's from rho_inf,
    gamma: float         # Bathe's trapezoidal sub-step's 1/4 and 1/2)
    rho_inf: float       # generalized-alpha's spectral radius at infinite frequency
    rtol: float
    max_iterations: int
    # newmark-events' parameters (EventNewmarkStepper's: max_events, samples, min_substep,
    # xtol)
    events: dict = field(default_factory=lambda: dict(EVENT_DEFAULTS))
    # the partitioned exchange ('fixed-point' or 'aitken', PartitionedStepper's settings:
    # interface_rtol, max_interface_iterations, aitken_initial), or None: one system
    coupling: Optional[str] = None
    interface: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        """The stepper's name, as the Python engine's (its messages): 'newmark/aitken' for
        an exchange, else the scheme's."""
        return f"newmark/{self.coupling}" if self.coupling else self.scheme

    def run(self, t_end: float, dt: float, max_halvings: int = 8, sample_interval: float = 0.0,
            state_interval: float = 0.0, q0=None, v0=None, t0: float = 0.0,
            progress: Optional[Callable] = None, progress_every_s: float = 2.0):
        return _run(self, t_end, dt, max_halvings, sample_interval, state_interval, q0, v0,
                    t0, progress, progress_every_s)


#: EventNewmarkStepper's location parameters as a run builds it (coupling.run.steppers
#: passes none of them: the run takes the stepper's defaults).
EVENT_DEFAULTS = {name: p.default for name, p in
                  inspect.signature(EventNewmarkStepper.__init__).parameters.items()
                  if name in ("max_events", "samples", "min_substep", "xtol")}


def prepare(model, scheme: str = "newmark", coupling: Optional[str] = None, probes=(),
            rtol: float = 1e-8, max_iterations: int = 30, beta: float = 0.25,
            gamma: float = 0.5, dt: Optional[float] = None, solver: str = "auto",
            exact: bool = False, rho_inf: float = 0.9, interface_rtol: float = 1e-8,
            max_interface_iterations: int = 50, aitken_initial: float = 0.1) -> Plan:
    """Serialise ``model`` for the kernel, or raise :class:`NativeUnsupported` naming what
    the kernel does not implement. ``probes`` are the Recorder's (name, row, quantity);
    ``dt`` [s] (the nominal step) only helps choose the solver.

    ``scheme``: 'newmark' (with ``beta`` and ``gamma``), 'newmark-events' (the same, with
    every switch located inside the step by EventNewmarkStepper's defaults),
    'generalized-alpha' (with ``rho_inf`` in [0, 1], as GeneralizedAlphaStepper) or 'bathe'
    (BatheStepper), with the Python steppers' ``rtol`` and ``max_iterations``.

    ``exact``: evaluate with numpy's own arithmetic (BLAS ddot and dgemv on dense rows and
    matrices, the dense LU per state), so that the run is bit for bit the Python engine's
    on this machine and BLAS; slower (O(n^2) per iteration), for verification.

    ``coupling``: 'fixed-point' or 'aitken' on a model with a housing block runs the
    partitioned exchange (coupling/partitioned.py PartitionedStepper: Newmark average
    acceleration whatever ``scheme``, with ``interface_rtol`` [-],
    ``max_interface_iterations`` and Aitken's first factor ``aitken_initial`` [-]); None or
    'condensed' runs one system."""
    _check_run(scheme, coupling, solver)
    rho_inf = float(rho_inf)
    partitioned = coupling in COUPLING_CODES and model.block is not None
    if partitioned:
        scheme, beta, gamma = "newmark", 0.25, 0.5        # PartitionedStepper's Newmark
    if scheme == "generalized-alpha":
        _, _, gamma, beta = alpha_parameters(rho_inf)     # ValueError outside [0, 1]
    elif scheme == "bathe":
        beta, gamma = 0.25, 0.5                           # its trapezoidal sub-step
    load()
    M, C, K = _matrices(model)
    kernel = KernelRecords(model.n, exact)
    index = _declare_elements(model, kernel)
    _declare_signals(model, kernel, index, probes)
    _check_signal_names(model, probes, kernel.names)
    arrays = _linear_arrays(model, M, C, K)
    if exact and solver == "woodbury":
        raise ValueError("the exact mode uses the dense solver")
    split = None
    if solver in ("auto", "woodbury") and not exact:
        split = _split_base(model, _coefficients(scheme, dt or 1e-5, beta, gamma, rho_inf),
                            kernel.tangent_slots, force=solver == "woodbury")
    chosen, n_perm = "dense", 0
    if split is not None:
        arrays.update(_woodbury_arrays(kernel, *split))
        chosen, n_perm = "woodbury", len(split[4])
    arrays.update(_record_arrays(kernel))
    if exact:
        arrays.update(dense_m=np.ascontiguousarray(M), dense_c=np.ascontiguousarray(C),
                      dense_k=np.ascontiguousarray(K), dense_am=np.abs(M), dense_ac=np.abs(C),
                      dense_ak=np.abs(K), dense_rows=kernel.dense_rows())
        chosen = "exact"
    interface = {}
    if partitioned:
        part = partition(model)
        arrays.update(hb_m=part.Mb, hb_c=part.Cb, hb_k=part.Kb, h_kx=part.K_HX, h_cx=part.C_HX,
                      seat_s=part.S, housing_dofs=np.asarray(part.housing, np.int32))
        interface = dict(n_housing_dofs=len(part.housing), n_seat_rows=part.S.shape[0],
                         interface_rtol=float(interface_rtol),
                         max_interface_iterations=int(max_interface_iterations),
                         aitken_initial=float(aitken_initial))
    # The kernel reads raw pointers: every array C-contiguous (a reversed view is not).
    arrays = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
    return Plan(model, arrays, kernel.names, len(kernel.nl_at), len(kernel.sig_at), chosen,
                n_perm, scheme, float(beta), float(gamma), rho_inf, rtol, max_iterations,
                coupling=coupling if partitioned else None, interface=interface)


def _check_run(scheme: str, coupling: Optional[str], solver: str) -> None:
    if scheme not in SCHEME_CODES:
        runs = ", ".join(repr(s) for s in SCHEME_CODES)
        raise NativeUnsupported(f"scheme {scheme!r} is Python-only (the native kernel runs "
                                f"{runs})")
    if coupling not in (None, "condensed", *COUPLING_CODES):
        raise NativeUnsupported(f"housing.coupling = {coupling!r} is not in the native kernel "
                                f"(it runs 'condensed', {', '.join(map(repr, COUPLING_CODES))})")
    if solver not in ("auto", "dense", "woodbury"):
        raise ValueError(f"solver {solver!r}: expected 'auto', 'dense' or 'woodbury'")


def _matrices(model):
    n = model.n
    M, C, K = (np.asarray(getattr(model, x), float) for x in ("M", "C", "K"))
    for name, A in (("M", M), ("C", C), ("K", K)):
        if A.shape != (n, n) or not np.all(np.isfinite(A)):
            raise NativeUnsupported(f"the model's {name} is not a finite {n} x {n} matrix")
    return M, C, K


def _declared(obj, method: str):
    """``method`` of obj's own class, or None: a subclass that inherits a record but may
    change the law behind it is not taken for its base."""
    return type(obj).__dict__.get(method)


def _declare_elements(model, kernel: KernelRecords) -> dict:
    """Every nonlinear element's record, in model order; {id(element): its index}."""
    index = {}
    for k, e in enumerate(model.nonlinear):
        declare = _declared(e, "kernel_record")
        if declare is None:
            raise NativeUnsupported(f"nonlinear element {k}: element {getattr(e, 'name', '')!r}"
                                    f" of type {type(e).__name__} is not in the native kernel")
        declare(e, kernel)
        if len(kernel.nl_at) != k + 1:
            raise ValueError(f"{type(e).__name__}.kernel_record declared "
                             f"{len(kernel.nl_at) - k} records, not one")
        index[id(e)] = k
    return index


def _declare_signals(model, kernel: KernelRecords, index: dict, probes) -> None:
    """The Recorder's signals, in its order: time, shaft speeds, the reporters' (an
    element's own, or a reporter's operations), the probes, the iterations."""
    kernel.signal("time", ["time_s"])
    for shaft in model.layout.shafts:
        idx = model.layout.shaft_torsion_indices(shaft)
        kernel.signal("mean_v", [f"speed_{shaft}_rad_per_s"], idx=kernel.ints(idx), n=len(idx))
    for e in model.reporters:
        names = kernel.element_signals.get(index.get(id(e), -1))
        if names:
            kernel.signal("element", names, element=index[id(e)])
        elif _declared(e, "kernel_signals") is not None:
            _declared(e, "kernel_signals")(e, kernel)
        else:
            raise NativeUnsupported(f"reporter {getattr(e, 'name', '')!r} of type "
                                    f"{type(e).__name__} is not in the native kernel")
    for name, w, quantity in probes:
        if quantity not in QUANTITIES:
            raise NativeUnsupported(f"probe {name}: quantity {quantity!r}")
        kernel.signal("row", [name], row=kernel.row(w), quantity=QUANTITIES[quantity])
    kernel.signal("iterations", ["iterations"])


def _check_signal_names(model, probes, names: list) -> None:
    """The Python Recorder's names must be the kernel's (one evaluation at rest checks)."""
    if len(set(names)) != len(names):
        dup = sorted({x for x in names if names.count(x) > 1})
        raise NativeUnsupported(f"signals recorded twice: {', '.join(dup)}")
    zero = np.zeros(model.n)
    py_names = (["time_s"] + [f"speed_{s}_rad_per_s" for s in model.layout.shafts]
                + list(model.signals(0.0, zero, zero, zero)) + [p[0] for p in probes]
                + ["iterations"])
    if py_names != names:
        raise NativeUnsupported("the model's signals are not the ones the native kernel "
                                f"records ({sorted(set(py_names) ^ set(names))})")


def _linear_arrays(model, M, C, K) -> dict:
    """M, and C and K on one pattern, in CSR (the residual's too, unless split); the DOF
    groups of the convergence test."""
    m_ptr, m_col, m_val = _csr(M)
    ck_ptr, ck_col, c_val, k_val = _csr_union([C, K])
    return dict(m_ptr=m_ptr, m_col=m_col, m_val=m_val, ck_ptr=ck_ptr, ck_col=ck_col,
                c_val=c_val, k_val=k_val, rs_ptr=ck_ptr, rs_col=ck_col, rsc_val=c_val,
                rsk_val=k_val, group=_groups(model.dof_names))


def _woodbury_arrays(kernel: KernelRecords, keep, K_b, C_b, M_b, terms) -> dict:
    """The Woodbury solver's base (on its pattern ``keep``, in a bandwidth-reducing order),
    the residual's C and K without the housed bearings, and their rank-one terms."""
    # The base factors in reverse Cuthill-McKee order: the beam's axial and two bending
    # chains and the torsion chains come apart, each a narrow band.
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    perm = np.asarray(reverse_cuthill_mckee(csr_matrix(keep), symmetric_mode=True), np.int32)
    ix = np.ix_(perm, perm)
    b_ptr, b_col, bk, bc, bm = _csr_union([K_b[ix], C_b[ix], M_b[ix]], keep[ix])
    rs_ptr, rs_col, rsc, rsk = _csr_union([C_b, K_b])
    perm_i = np.array([[kernel.row(u), kernel.row(w)] for u, w, _, _ in terms],
                      np.int32).reshape(-1, 2)
    perm_d = np.array([[k, c] for _, _, k, c in terms], float).reshape(-1, 2)
    return dict(b_perm=perm, rs_ptr=rs_ptr, rs_col=rs_col, rsc_val=rsc, rsk_val=rsk,
                b_ptr=b_ptr, b_col=b_col, bk_val=bk, bc_val=bc, bm_val=bm, perm_i=perm_i,
                perm_d=perm_d)


def _record_arrays(kernel: KernelRecords) -> dict:
    """The rows, pools and records the elements and signal operations declared."""
    return dict(row_ptr=np.asarray(kernel.row_ptr, np.int32),
                row_idx=np.asarray(kernel.row_idx, np.int32),
                row_val=np.asarray(kernel.row_val, float),
                ipool=np.concatenate(kernel.ipool + [np.zeros(1, np.int32)]),
                dpool=np.concatenate(kernel.dpool + [np.zeros(1)]),
                records=np.frombuffer(bytes(kernel.records) or bytes(8), np.uint8).copy(),
                nl_at=np.asarray(kernel.nl_at or [0], np.int32),
                sig_at=np.asarray(kernel.sig_at, np.int32))


def _csr_union(mats, keep=None):
    """CSR of several same-shape matrices on the union of their patterns (or ``keep``)."""
    mask = keep if keep is not None else np.any([np.asarray(A) != 0.0 for A in mats], axis=0)
    ptr, col = [0], []
    vals = [[] for _ in mats]
    for i in range(mask.shape[0]):
        j = np.flatnonzero(mask[i])
        col.extend(j.tolist())
        for v, A in zip(vals, mats):
            v.append(np.asarray(A)[i, j])
        ptr.append(len(col))
    return (np.asarray(ptr, np.int32), np.asarray(col, np.int32),
            *[np.concatenate(v) if v else np.zeros(0) for v in vals])


def _groups(names) -> np.ndarray:
    """The Newton core's DOF groups (rotor.integrators.newton.dof_groups) as a group index
    per DOF."""
    out = np.full(len(names), -1, np.int32)
    for i, g in enumerate(dof_groups(names)):
        out[g] = i
    return out


def _coefficients(scheme: str, dt: float, beta: float, gamma: float, rho_inf: float):
    """The (cK, cC, cM) of every K_eff the scheme factors at the nominal step dt [s]: the
    Python steppers' ``coefficients`` (Bathe: its trapezoidal half step's and its
    backward-Euler sub-step's, BatheStepper._bdf_equations)."""
    if scheme == "generalized-alpha":
        am, af, gamma, beta = alpha_parameters(rho_inf)
        return [(1.0 - af, (1.0 - af) * gamma / (beta * dt), (1.0 - am) / (beta * dt * dt))]
    if scheme == "bathe":
        h = 0.5 * dt
        return [(1.0, 0.5 / (0.25 * h), 1.0 / (0.25 * h * h)), (1.0, 3.0 / dt, 9.0 / (dt * dt))]
    # Newmark's (newmark-events' sub-steps of other lengths factor the same pattern with a
    # larger M term)
    return [(1.0, gamma / (beta * dt), 1.0 / (beta * dt * dt))]


def _split_base(model, coefficients, tangent_slots: int, force: bool = False):
    """The Woodbury split of K_eff = cK K + cC C + cM M (``coefficients``: the scheme's
    (cK, cC, cM), one or more): a base (every linear term but the bearings that sit in a
    housing seat) and the housed bearings' rank-one terms (u, w, k, c). Returns (base
    pattern mask, K_b, C_b, M, terms) or None when the base would not be cheaper than the
    dense matrix (unless ``force``; ``tangent_slots``: the elements' rank-one tangent
    terms, which cost as much each). K_b and C_b are exact (what is left of the housed
    bearings' entries is cancellation residue, set to zero): the residual uses them; the
    factorization uses them on the pattern ``keep``, the union over the coefficients."""
    lay = model.layout
    K_b = np.array(model.K, float)
    C_b = np.array(model.C, float)
    M = np.asarray(model.M, float)
    sizeK = np.abs(model.K).copy()
    sizeC = np.abs(model.C).copy()
    terms = []
    if not lay.torsion_only:
        for br in model.elements:
            if not isinstance(br, Bearing) or br.seat not in lay.seat_rows:
                continue
            wa, w2, w3 = br.rows(lay)
            for w, k, c in ((wa, br.k1, br.c_a), (w2, br.k_r, br.c_r), (w3, br.k_r, br.c_r)):
                if k == 0.0 and c == 0.0:
                    continue
                outer = np.outer(w, w)
                K_b -= k * outer
                C_b -= c * outer
                sizeK += abs(k) * np.abs(outer)
                sizeC += abs(c) * np.abs(outer)
                terms.append((w, w, float(k), float(c)))
    # What is left of a housed bearing's entries is cancellation residue.
    K_b[np.abs(K_b) <= 1e-13 * sizeK] = 0.0
    C_b[np.abs(C_b) <= 1e-13 * sizeC] = 0.0
    keep = np.zeros(K_b.shape, bool)
    for cK, cC, cM in coefficients:
        A = cK * np.abs(K_b) + cC * np.abs(C_b) + cM * np.abs(M)
        d = np.sqrt(np.diag(A))
        # Entries below 1e-14 of the diagonal scale change the factors at round-off level
        # only (such as the 1e-17 torsion parts of a disk's diametral rows on a skew shaft).
        keep |= A > 1e-14 * np.outer(d, d)
    np.fill_diagonal(keep, True)
    n = model.n
    i, j = np.nonzero(keep)
    start = np.arange(n)
    np.minimum.at(start, np.maximum(i, j), np.minimum(i, j))
    envelope = int(np.sum(np.arange(n) - start))
    n_slots = len(terms) + tangent_slots
    cost = 4 * envelope + 4 * n + 2 * n * n_slots
    if cost > 0.8 * n * n and not force:
        return None
    return keep, K_b, C_b, M, terms
