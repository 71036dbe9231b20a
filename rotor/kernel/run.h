// GEARS native time-stepping kernel: an implicit scheme (Newmark's average acceleration,
// with or without its switches located inside the step, generalized-alpha or Bathe's
// composite scheme) iterated to a small unbalanced force, the whole time loop of a
// serialised RotorModel (rotor/native).
//
// It is a transcription of the Python reference, and follows it operation by operation
// where the order of floating-point operations is cheap to keep:
//   rotor/integrators/base.py    integrate: nominal dt grid, halving on failure, energy audit
//                                (run.cpp, step.cpp)
//   rotor/integrators/newton.py  NewtonCore: increment form, modified Newton, one
//                                factorization per (scheme's tag, dt, discrete state),
//                                relative test per DOF group with the round-off floor and
//                                the scale floor, SurfaceHold (step.cpp, solver.cpp)
//   rotor/integrators/newmark.py, generalized_alpha.py, bathe.py: the schemes' hooks and
//                                steps (step.cpp)
//   rotor/integrators/events.py  EventNewmarkStepper: held sub-steps, detection and Illinois
//                                location of the switches, the switch (events.cpp)
//   rotor/elements.py, rotor/gear.py, coupling/modal_housing.py: the force laws
//                                (elements.cpp), each built from its record (gk_records.h)
//   rotor/model.py               RotorModel: forces, potential, energy (model.cpp)
//   coupling/run/results.py          Recorder: samples every sample_interval, states every
//                                state_interval (recorder.cpp)
// Matrix-vector products are sparse (CSR) and sum in another order than numpy's dense
// BLAS, so the two engines agree to round-off, not bit for bit. The exact mode (spec.exact)
// calls the BLAS that numpy calls (ddot, dgemv on the dense arrays) wherever numpy does,
// which makes the run the Python engine's bit for bit on the same machine (O(n^2) per
// iteration: a check of the transcription, and of what round-off decides).
//
// The files: numeric.h (numpy's arithmetic), linalg.h/.cpp (rows, CSR, envelope and small
// LU), solver.h/.cpp (the factorizations of K_eff: dense, Woodbury), elements.h/.cpp,
// model.h/.cpp, step.h/.cpp (the Newton iteration, the schemes, halving, the energy audit),
// events.h/.cpp (newmark-events' step),
// recorder.h/.cpp, run.h/.cpp (this run: the time loop), abi.cpp (the C ABI of
// gears_kernel.h).
#ifndef GEARS_KERNEL_RUN_H
#define GEARS_KERNEL_RUN_H

#include <cstdint>

#include "gears_kernel.h"
#include "model.h"
#include "recorder.h"
#include "solver.h"
#include "step.h"

namespace gk {

// One run: the model, its solver, stepper, audit and recorder, and where the time loop is.
class Run {
 public:
  // From the spec (copied; its arrays must outlive the run). Throws Refusal.
  void build(const gk_spec &spec);
  // Advance until done, failed, or `budget` [s] of wall time is spent (<= 0: no budget);
  // returns st.state.
  int run(double budget);
  gk_status st{};

 private:
  bool step(State &next);   // the next nominal step into next: false when the run stops
  void publish();

  gk_spec sp_{};
  Model model_;
  LinearSolver solver_;
  Stepper stepper_;
  EnergyAudit audit_;
  Recorder recorder_;
  State cur_;
  int64_t k_next_ = 1;               // index of the next nominal step
  int64_t total_steps_ = 0;
  bool started_ = false, finished_ = false, failed_ = false;
};

}  // namespace gk

#endif
