// GEARS kernel: Newmark's method with every switch of a contact flank or a bearing branch
// located inside the step (events.cpp; docs/numerics.md, "Contact events").
//
// Transcribed from rotor/integrators/events.py, EventNewmarkStepper, routine by routine:
//   step          EventNewmarkStepper.step: held trial, detection, location, switch, loop
//   held_step     .held_step: a Newmark sub-step with the discrete states held
//                 (evaluate_in), a one-off length's factors dropped
//   consistent    .consistent: the state past a switch under the elements' own law, with
//                 a = M^-1 (f - C v - K q) on the rows with mass
//   plain_rest    ._plain_rest: the rest of a step as one plain Newmark step
//   book          ._book: the work of f_n - C v over one piece, trapezoidal
//   may_cross     ._may_cross_inside
//   detect        ._detect: the bracket of the first sign change of a held trial
//   interpolant_root, locate, illinois, hermite: ._interpolant_root, ._locate, _illinois,
//                 _hermite
// on the one Newton routine (Newton::solve with Newmark's hooks), the same arithmetic in the
// same order, so that the exact mode is the Python engine's run bit for bit, the located
// switches and the statistics included.
#ifndef GEARS_KERNEL_EVENTS_H
#define GEARS_KERNEL_EVENTS_H

#include <cstdint>
#include <vector>

#include "gears_kernel.h"
#include "model.h"
#include "step.h"

namespace gk {

// EventNewmarkStepper.stats: what locating the switches cost, and its safeguards, over the
// run (the Python run's RunStats.extra, summary.json).
struct EventStats {
  int64_t events = 0;                // switches located
  int64_t location_substeps = 0;     // held sub-steps spent locating them
  int64_t max_per_step = 0;          // the most located in one step
  int64_t limit_reached = 0;         // steps whose rest was one plain step at max_events
  int64_t min_substep_clamps = 0;    // switches stepped to at the shortest piece
  int64_t unconfirmed = 0;           // interior sign changes no held sub-step confirmed
  int64_t plain_pieces = 0;          // pieces redone as plain steps (a switch of an
                                     // element without switching functions: none here)
};

class EventNewmark {
 public:
  // The stepper of `newmark` (Newmark's beta, gamma) on `newton`, with gk_spec's event_*.
  void build(Model &model, Newton &newton, const Newmark &newmark, const gk_spec &sp);
  // One step from s0 over dt into out (EventNewmarkStepper.step): Newton's outcome, the
  // iterations of every sub-step, and, failed, which solve failed (sub: GK_SUBSTEP_HELD
  // or GK_SUBSTEP_STEP, the plain rest).
  int step(const State &s0, double dt, State &out, int &iters);
  // The work [J] of f_n - C v over the last step, booked piece by piece (step_work).
  double step_work = 0.0;
  EventStats stats;
  int sub = GK_SUBSTEP_STEP;

 private:
  int held_step(const State &s, double h, bool keep_factors, State &out, int &iters);
  void consistent(double t, const State &at, State &out);   // (t, at.q, at.v)
  int plain_rest(const State &s, double h, double t_end, int events, int iterations,
                 State &out, int &iters);
  void book(const State &a, const State &b);
  void done(State &s1, double t_end, int events);
  bool flips(const double *g) const;     // any (g > 0) != b0
  bool may_cross(double h, const Vec &g0, const Vec &g1) const;
  // _detect: found (hi, G_hi, the payload *hi_state, the guess, the iterations spent) or
  // not; a Newton outcome.
  int detect(const State &s, State &s1, double h, bool &found, double &hi, State *&hi_state,
             bool &have_guess, double &guess, int &iters);
  double interpolant_root(const State &s, const State &s1, double h, double lo,
                          const Vec &g_lo, double hi, const Vec &g_hi);
  // sub: in, the payload at hi (detect's hi_state); out, the sub-step ending at theta
  int locate(const State &s, double h, double tol, double hi, bool have_guess, double guess,
             double &theta, State *&sub, int &iters);
  void hermite(const State &s, const State &s1, double h, double th, double *q, double *v) const;
  template <class Eval, class Take>
  int illinois(Eval eval, Take take_hi, double lo, const Vec &G_lo, double &hi, Vec &G_hi,
               double tol, bool have_guess, double guess, int max_iterations);

  Model *m_ = nullptr;
  Newton *newton_ = nullptr;
  Newmark newmark_;
  int max_events_ = 16, samples_ = 8;
  double min_substep_ = 1e-6, xtol_ = 1e-12;
  int n_sw_ = 0;                     // switching functions
  std::vector<int8_t> held_;         // the piece's discrete states, held
  std::vector<uint8_t> b0_;          // g0 > 0
  Vec g0_, g1_, g_, g_b_;            // at the piece's start, the trial's end, a trial; the
  double h_b_ = 0.0;                 // history: g at the previous piece's start, its length
  bool history_ = false;
  // _memo: the switching values at the last returned state and the history before it,
  // valid when the last step ended without a switch (its result is the next step's start)
  bool memo_ = false;
  Vec memo_g1_, memo_g0_;
  double memo_h_ = 0.0;
  State cur_, x_, y_;                // the piece's start after a switch; sub-steps
  Vec W_lo_, W_hi_, G_lo_, G_hi_, ip_hi_, g_trial_;  // the brackets' scratch
  Vec qh_, vh_;                      // a point of the interpolant
  std::vector<double> widths_;
  Vec zero_, scratch_g_, scratch_dq_, Ma_;
};

}  // namespace gk

#endif
