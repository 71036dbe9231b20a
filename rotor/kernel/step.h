// GEARS kernel: the step (step.cpp). The Newton iteration of one (sub-)step, driven by a
// scheme's coefficients and hooks; the schemes: Newmark's average acceleration,
// generalized-alpha and Bathe's composite scheme; the halving of a step that fails; the
// energy audit.
//
// Transcribed from rotor/integrators/newton.py (NewtonCore.solve: increment form,
// modified Newton, the relative test per DOF group with the round-off and scale floors,
// the SurfaceHold on a switching surface), newmark.py (NewmarkStepper), generalized_alpha.py
// (GeneralizedAlphaStepper), bathe.py (BatheStepper) and rotor/integrators/base.py
// (integrate's _advance and EnergyAudit); newmark-events' step is events.h's, on this
// Newton routine.
#ifndef GEARS_KERNEL_STEP_H
#define GEARS_KERNEL_STEP_H

#include <cstdint>
#include <memory>
#include <vector>

#include "gears_kernel.h"
#include "model.h"
#include "solver.h"

namespace gk {

// The sizes of each DOF's acceleration, velocity and position before their terms cancel
// (a scheme's _roundoff: newton.py NewtonCore.roundoff_sizes then weighs them with |M|,
// |C|, |K| into the round-off level of each residual entry).
struct Sizes {
  double *acc, *vel, *pos;
};

// A balance that weighs the old state's terms into the residual: each of its five terms
// (f_c, f_n, M a, C v, K q) is w x1 + x0, x1 the iterate's and x0 the old state's share
// (generalized-alpha's balance at its intermediate instant).
struct Balance {
  double w[5] = {1.0, 1.0, 1.0, 1.0, 1.0};
  Vec old[5];
};

// What a time-integration scheme supplies to the Newton iteration of one (sub-)step
// (newton.py Equations): the iteration works on the increment delta = q1 - q_ref with the
// scheme's predictor, kinematics, K_eff coefficients and round-off sizes, and on the
// balance r = t_c + t_n - t_M - t_C - t_K of its terms. Newmark's terms are the iterate's
// own; generalized-alpha's weigh the old state's into them (balance()); Bathe's
// backward-Euler sub-step refers to the half step (its own member) beside s0.
class Scheme {
 public:
  virtual ~Scheme() = default;
  // Which K_eff family it factors (Equations.tag).
  virtual FactorTag tag() const = 0;
  // The increment the iteration starts from.
  virtual void predict(const State &s0, double dt, double *delta) const = 0;
  // q1, v1, a1 of the iterate delta.
  virtual void kinematics(const State &s0, double dt, const double *delta, double *q1,
                          double *v1, double *a1) const = 0;
  virtual Coefficients matrix(double dt) const = 0;
  // The round-off sizes of the iterate (delta, its v1).
  virtual void sizes(const State &s0, double dt, const double *delta, const double *v1,
                     const Sizes &out) const = 0;
  // The old state's share of the residual, or null (the terms are the iterate's own).
  virtual const Balance *balance() const { return nullptr; }
  // The rows solved for (1 on them), the others held at the predicted increment
  // (Equations.rows), or null for all of them.
  virtual const uint8_t *solved_rows() const { return nullptr; }
};

// Newmark's method in the increment (NewmarkStepper.kinematics, .predict, ._roundoff):
//   a1 = (delta - dt v0) / (beta dt^2) - (1 / (2 beta) - 1) a0
//   v1 = v0 + dt ((1 - gamma) a0 + gamma a1)
// from a1 = a0; K_eff = K + gamma / (beta dt) C + M / (beta dt^2). Also Bathe's
// trapezoidal sub-step (beta = 1/4, gamma = 1/2 over dt / 2; BatheStepper._roundoff is
// Newmark's).
class Newmark final : public Scheme {
 public:
  Newmark(double beta = 0.25, double gamma = 0.5) : beta_(beta), gamma_(gamma) {}
  double beta() const { return beta_; }
  double gamma() const { return gamma_; }
  FactorTag tag() const override { return TAG_NEWMARK; }
  void predict(const State &s0, double dt, double *delta) const override;
  void kinematics(const State &s0, double dt, const double *delta, double *q1, double *v1,
                  double *a1) const override;
  Coefficients matrix(double dt) const override;
  void sizes(const State &s0, double dt, const double *delta, const double *v1,
             const Sizes &out) const override;

 private:
  double beta_, gamma_;
};

// Generalized-alpha (GeneralizedAlphaStepper, Chung-Hulbert in the convention that weighs
// the old values): Newmark's kinematics and predictor with the beta, gamma of rho_inf
// (alpha_parameters), and the balance at the intermediate instant
//   (1 - am) M a1 + am M a0 + (1 - af) (C v1 + K q1) + af (C v0 + K q0)
//       = (1 - af) F1 + af F0,   F = f_c + f_n,
// F0 the forces of the step that made s0 (State::fc, fn); K_eff = (1 - af) (K + K_t) +
// (1 - af) gamma / (beta dt) (C + C_t) + (1 - am) / (beta dt^2) M.
class GeneralizedAlpha final : public Scheme {
 public:
  // alpha_parameters(rho_inf), rho_inf in [0, 1] (the plan and Stepper::build check it).
  explicit GeneralizedAlpha(double rho_inf = 0.9);
  // The old state's share of the balance for a step from s0 (GeneralizedAlphaStepper.
  // equations): am M a0, af C v0, af K q0, af f_c0, af f_n0.
  void pose(Model &model, const State &s0);
  FactorTag tag() const override { return TAG_ALPHA; }
  void predict(const State &s0, double dt, double *delta) const override;
  void kinematics(const State &s0, double dt, const double *delta, double *q1, double *v1,
                  double *a1) const override;
  Coefficients matrix(double dt) const override;
  void sizes(const State &s0, double dt, const double *delta, const double *v1,
             const Sizes &out) const override;
  const Balance *balance() const override { return &balance_; }
  double am = 0.0, af = 0.0, beta = 0.25, gamma = 0.5;

 private:
  Newmark newmark_;
  Balance balance_;
  Vec Ma0_;
};

// Bathe's second sub-step, three-point backward Euler from (t0, t_h) to t1 = t0 + dt
// (BatheStepper._bdf_equations, ._bdf_kinematics, ._roundoff_bdf):
//   v1 = (3 delta - (q_h - q0)) / dt,   a1 = (v0 - 4 v_h + 3 v1) / dt,
// in the increment delta = q1 - q_h, from a quadratic extrapolation of the half step;
// K_eff = K + 3 C / dt + 9 M / dt^2.
class BackwardEuler3 final : public Scheme {
 public:
  const State *half = nullptr;      // the trapezoidal sub-step's end (t_h = t0 + dt / 2)
  FactorTag tag() const override { return TAG_BDF; }
  void predict(const State &s0, double dt, double *delta) const override;
  void kinematics(const State &s0, double dt, const double *delta, double *q1, double *v1,
                  double *a1) const override;
  Coefficients matrix(double dt) const override;
  void sizes(const State &s0, double dt, const double *delta, const double *v1,
             const Sizes &out) const override;
};

// The Newton iteration of one (sub-)step (newton.py NewtonCore): from s0 over dt into s1,
// to a small unbalanced force r = t_c + t_n - t_M - t_C - t_K (the scheme's balance of
// f_c, f_n, M a1, C v1, K q1), with one factorization of K_eff per (scheme's tag, dt,
// discrete state) (a modified Newton: the state-dependent slopes stay out of K_eff).
class Newton {
 public:
  // INTERFACE: not Newton's own, a partitioned exchange's (partitioned.h)
  enum Outcome {
    CONVERGED = 0, NON_FINITE = 1, NO_CONVERGENCE = 2, NON_FINITE_ITERATE = 3, NO_REGIME = 4,
    INTERFACE = 5
  };
  void build(Model &model, LinearSolver &solver, const gk_spec &sp);
  // CONVERGED (s1 and iters set), NON_FINITE (the residual), NON_FINITE_ITERATE,
  // NO_CONVERGENCE or NO_REGIME (why_* set): the outcomes of rotor/integrators/newton.py's
  // solve. A step whose end lies on a switching surface where a force jumps is held there
  // (newton.py SurfaceHold: the Filippov solution) and restarts past it: `switched`, and
  // `switch_work` is its own work from s0 with the held loads [J] (NewmarkStepper.
  // end_state). The step ends at t1 = s0.t + dt.
  //
  // `held` (Equations.forces of a held law): the elements' discrete states held at these
  // values of their bits (Element::forces_held; newmark-events' held sub-steps), or null
  // for their own law. `keep_factor` false: the factors this solve used are dropped after
  // it (NewtonCore.solve: a one-off step length), whether it converged or not.
  int solve(const Scheme &scheme, const State &s0, double dt, State &s1, int &iters,
            const int8_t *held = nullptr, bool keep_factor = true);
  // a = M^-1 (f_c + f_n - C v - K q) on the rows with mass, 0 on the massless ones, from the
  // given terms (NewtonCore.consistent_acceleration, EventNewmarkStepper.consistent: the
  // same LU of M's rows with mass, scipy's lu_factor / lu_solve).
  void consistent_acceleration(const double *fc, const double *fn, const double *Cv,
                               const double *Kq, double *a);
  // The last iterate (Solution's delta, q1, v1, f_c, f_n): a partitioned exchange goes on
  // from it, and its forces are the held loads' when it ended on a switching surface.
  const Vec &delta() const { return delta_; }
  const Vec &q1() const { return q1_; }
  const Vec &v1() const { return v1_; }
  const Vec &fc() const { return fc_; }
  const Vec &fn() const { return fn_; }
  const Vec &Cv() const { return Cv_; }   // C v1 and K q1 of the last iterate (its own)
  const Vec &Kq() const { return Kq_; }
  int why_kind = 0;                 // the last failure: its Outcome,
  double why_t1 = 0.0, why_dt = 0.0;   // the time it aimed at [s] and its step [s]
  double why_load = 0.0, why_hi = 0.0;  // NO_REGIME: the load needed, its bound [N]
  bool switched = false;
  double switch_work = 0.0;

 private:
  int newton(const Scheme &scheme, const State &s0, double dt, State &s1, int &iters);
  void iterate(const Scheme &scheme, const State &s0, double dt);
  bool residual(double t1, bool have_corr);
  bool converged(bool have_corr);
  void accept(double t1, State &s1);
  void roundoff_sizes();
  double roundoff(int i);
  bool above_roundoff(int gi, double level);
  // the hold on a switching surface (SurfaceHold)
  bool cycles() const;
  bool start_hold();
  void surface_rows(const double *q, const double *v);
  bool on_surface() const;
  void hold_correct(const Factor &f, double cK);
  bool loads_ok();
  void restart(const State &s0, State &s1);
  double dot(const double *x, const double *y) const;

  std::vector<std::vector<uint8_t>> history_;   // the iterates' discrete states
  bool hold_ = false;
  std::vector<int8_t> mode_held_, mode_on_;     // per state bit: -1 own law, 0 off, 1 on
  std::vector<std::pair<int, int>> surf_;       // (element, its own bit) of each switch
  std::vector<double> lam_, g_, hi_;            // loads [N], surface values [m], bounds [N]
  std::vector<Vec> W_, N_, Xn_;                 // dense rows per switch
  Vec xr_, fc_on_, fn_on_, a_on_, rhs_, abs1_, abs2_;
  std::vector<uint8_t> bits_on_;
  std::vector<int> massive_, m_piv_;            // M's rows with mass, their dense LU
  Vec m_lu_;
  bool m_lu_built_ = false;

  Model *m_ = nullptr;
  LinearSolver *solver_ = nullptr;
  const gk_spec *sp_ = nullptr;
  int n_ = 0;
  std::vector<uint8_t> bits_;       // the discrete state of the iterate
  const int8_t *held_ = nullptr;    // solve's `held`: the states held, or null
  bool keep_factor_ = true;
  std::vector<std::vector<uint8_t>> used_;   // the states factored (keep_factor_ false)
  std::vector<double> floors_;      // each group's force level seen so far, times 1e-6
  Vec delta_, corr_, q1_, v1_, a1_, fc_, fn_, r_, Ma_, Cv_, Kq_;
  Vec tw_[5];                       // the weighted terms of a balance (Scheme::balance)
  const double *terms_[5] = {};     // the residual's five terms: the iterate's or tw_
  const Balance *balance_ = nullptr;
  // the iterate's round-off sizes (made when the test first needs them), and in the exact
  // mode the round-off level of every entry
  Vec acc_, vel_, pos_, ro_, tmp_, tmp2_;
  bool sizes_made_ = false;
  const uint8_t *rows_ = nullptr;   // the rows solved for (Scheme::solved_rows), or null
  const Scheme *scheme_ = nullptr;  // the (sub-)step being solved: its s0 and dt
  const State *s0_ = nullptr;
  double dt_ = 0.0;
  std::vector<double> g_res_, g_scale_, g_corr_, g_delta_;   // per group, this iterate
};

// Why a step failed even after its halvings (gk_status's fail_* and why_* of kind 1).
struct StepFailure {
  double t = 0.0, dt = 0.0;          // the failing sub-step's start and size [s]
  int depth = 0;                     // its halvings
  int why_kind = 0;                  // Newton's outcome there
  double why_t1 = 0.0, why_dt = 0.0;
  double why_load = 0.0, why_hi = 0.0;   // NO_REGIME: the load needed and its bound [N]
  int sub = 0;                       // GK_SUBSTEP_*: which of the scheme's sub-steps
  // INTERFACE: the exchanges made, the seat-motion residual's first and last sizes [m]
  int exchanges = 0;
  double first = 0.0, last = 0.0;
};

struct EventStats;
class EventNewmark;
class Partitioned;

// One nominal step, or two half steps (recursively) when it fails (integrate's _advance),
// each step the scheme's (gk_spec.scheme).
class Stepper {
 public:
  Stepper();
  ~Stepper();
  void build(Model &model, LinearSolver &solver, const gk_spec &sp);
  // From s over dt into out; false (and `failure`) when even the halvings fail.
  bool advance(const State &s, double dt, int halvings_left, int depth, State &out,
               int64_t &iterations, int64_t &halvings);
  StepFailure failure;
  // base.py _booked_work: the step's work [J] over its pieces when a piece ended on a
  // switching surface or the scheme books every piece (newmark-events: `booked`), its
  // other pieces by the trapezoidal rule.
  bool booked = false;
  double work = 0.0;
  // newmark-events' statistics over the run (EventNewmarkStepper.stats), or null
  const EventStats *event_stats() const;
  // the partitioned exchange (gk_spec.coupling), or null
  const Partitioned *partitioned() const { return partitioned_.get(); }

 private:
  // One step of the scheme from s over dt into out (NewmarkStepper.step,
  // GeneralizedAlphaStepper.step, BatheStepper.step, EventNewmarkStepper.step): Newton's
  // outcome, the iterations (over all sub-steps) and, failed, the sub-step that failed
  // (sub_).
  int step(const State &s, double dt, State &out, int &iters);
  int32_t scheme_ = GK_SCHEME_NEWMARK;
  Newmark newmark_;                  // also Bathe's trapezoidal sub-step
  GeneralizedAlpha alpha_;
  BackwardEuler3 bdf_;
  std::unique_ptr<EventNewmark> events_;   // newmark-events (events.h), on newmark_
  std::unique_ptr<Partitioned> partitioned_;   // the exchange (partitioned.h), on newmark_
  State half_;                       // Bathe's state at the half step
  int sub_ = 0;                      // GK_SUBSTEP_* of the last step's failure
  Newton newton_;
  Model *m_ = nullptr;
  std::vector<State> pool_;          // scratch states for the halving recursion
  Vec scratch_g_, scratch_dq_;
};

// The work of f_n - C v from s0 to s1 by the trapezoidal rule [J] (EnergyAudit.update).
double trapezoid_work(const Model &m, const State &s0, const State &s1, Vec &g, Vec &dq);

// The energy balance E - E0 - W (EnergyAudit): the mechanical energy against the work of
// the non-conservative forces, trapezoidal along the step.
class EnergyAudit {
 public:
  void start(Model &model, const State &s0);
  // Books the step s0 -> s1 (its work by the trapezoidal rule, or `work` [J] when the
  // stepper booked it, base.py EnergyAudit.update); returns E of s1 [J].
  double update(const State &s0, const State &s1, const double *work = nullptr);
  // EnergyAudit.gain's budget: |E0| + the positive work put in [J].
  double budget() const;
  double E0 = 0.0, W = 0.0, W_in = 0.0, E_max = 0.0, residual = 0.0, residual_max = 0.0;

 private:
  Model *m_ = nullptr;
  Vec g_, dq_;                       // exact mode's scratch
};

}  // namespace gk

#endif
