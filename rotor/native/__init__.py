"""The native engine: a built RotorModel serialised into plain arrays and run by the
compiled kernel (rotor/kernel, built by CMake into ``build/libgears_kernel.so``), which
runs the whole time loop with no Python call per step.

The kernel is a transcription of the Python reference (rotor/integrators/base.py
``integrate``, the Newton core of newton.py and the steppers of newmark.py,
generalized_alpha.py and bathe.py and coupling/partitioned.py's exchange, the force laws of rotor/elements.py,
rotor/gear.py and the housing's motor reaction, the Recorder of coupling/run/results.py, with the sampling rule of rotor/sampling.py); the
Python engine stays the reference and the two agree to round-off.

What the kernel runs (anything else raises :class:`NativeUnsupported`, whose message names
the element or scheme, so that the caller falls back to Python and says why):

- the schemes ``newmark`` (average acceleration), ``newmark-events`` (the same, with every
  switch of a flank or a bearing branch located inside the step by held sub-steps, its
  statistics in the run's extra as EventNewmarkStepper's), ``generalized-alpha`` (with the
  scene's rho_inf) and ``bathe`` (the trapezoidal half step, then three-point backward
  Euler), with the rtol / max_iterations / max_halvings of the scene, the energy audit, the
  halving and the hold on a switching surface as in Python, and the condensed housing (its
  modal coordinates are just more linear DOFs of M, C, K);
- the partitioned couplings ``fixed-point`` and ``aitken`` (coupling/partitioned.py
  PartitionedStepper, rotor/kernel/partitioned.h): the rotor's Newmark step by the same
  Newton routine on the rotor's rows (a factor of K_eff[R, R]), the housing's own linear
  step, the seat-motion exchange with its Aitken relaxation and its divergence message,
  the exchanges per step in the run's extra;
- nonlinear elements: gear impact (pitch errors none / paper / sinusoid / table, the
  no-pull clamp), bilinear axial bearings, quadratic losses, the motor (linear or table
  law, pulsation, switch-on time), the motor's reaction on the housing, disk unbalance,
  gyroscopic terms; linear bearings, disks, linear losses and the housing are in M, C, K.
  Each such element class declares its own kernel record (``kernel_record``, or
  ``kernel_signals`` for one that only reports; rotor/elements.py ``Nonlinear``), one of
  the records of rotor/kernel/gk_records.h; an element whose class declares none is
  refused by name;
- recording: exactly the Recorder's signals (same names, same order) every
  ``sample_interval`` [s] and the whole q every ``state_interval`` [s], into preallocated
  arrays.

Linear algebra: M and C, K are CSR. The solver ``woodbury`` factors, once per dt, a base
matrix (the rotor's band and the housing's diagonal, an envelope LU) and adds every
bearing-to-housing coupling and every active contact or knee as a rank-one term
(Sherman-Morrison-Woodbury), so that a discrete state costs a capacitance matrix of a few
rows; ``dense`` factors the whole K_eff per state with LAPACK, as the Python stepper does.
``auto`` takes ``woodbury`` when the split is clean and cheaper. Each Woodbury
factorization is checked against K_eff and falls back to dense when not accurate.

``exact=True`` (the engine 'native-exact') evaluates with numpy's own arithmetic: BLAS
ddot and dgemv on the dense rows and matrices wherever numpy calls them, and the dense LU.
The run is then the Python engine's bit for bit on the same machine and BLAS (states,
iteration counts, energy audit, newmark-events' located switches and location sub-steps),
at O(n^2) per iteration. The fast mode agrees to round-off; where the reference's
convergence test is decided by round-off (a residual entry at its round-off floor decides
the correction test), it may take one iteration more or less at that step, as the Python
engine itself does with its matrices in another memory order, and newmark-events a few
location sub-steps more or fewer where round-off decides a switch bracket's last signs
(tests/test_native.py).

The package: ``library`` (where the library is, its C structs, the checks at load: ABI
version, struct sizes, source hash, the records' layout), ``records`` (the mirror of
gk_records.h and the :class:`~rotor.native.records.KernelRecords` builder the elements
fill), ``plan`` (:func:`prepare` and :class:`Plan`: the matrices, the records, the signals,
the Woodbury split), ``run`` (the run in the kernel, its :class:`Recording` and
statistics).
"""
from __future__ import annotations

from .library import (ABI_VERSION, LIBRARY, ROOT, SOURCES, NativeUnavailable, NativeUnsupported,
                      available, library_path, load, source_hash)
from .plan import Plan, prepare
from .run import Recording

__all__ = ["NativeUnsupported", "NativeUnavailable", "Plan", "Recording", "available",
           "library_path", "load", "prepare"]

