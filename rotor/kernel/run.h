// GEARS native time-stepping kernel: Newmark's average acceleration iterated to a small
// unbalanced force, the whole time loop of a serialised RotorModel (rotor/native.py).
//
// It is a transcription of the Python reference, and follows it operation by operation
// where the order of floating-point operations is cheap to keep:
//   rotor/integrators/base.py    integrate: nominal dt grid, halving on failure, energy audit
//   rotor/integrators/newmark.py NewmarkStepper: increment form, modified Newton, one
//                                factorization per (dt, discrete state), relative test per
//                                DOF group with the round-off floor and the scale floor
//   rotor/elements.py, rotor/gear.py, coupling/modal_housing.py: the force laws
//   coupling/results.py          Recorder: samples every sample_interval, states every
//                                state_interval
// Matrix-vector products are sparse (CSR) and sum in another order than numpy's dense
// BLAS, so the two engines agree to round-off, not bit for bit. The exact mode (spec.exact)
// calls the BLAS that numpy calls (ddot, dgemv on the dense arrays) wherever numpy does,
// which makes the run the Python engine's bit for bit on the same machine (O(n^2) per
// iteration: a check of the transcription, and of what round-off decides).
//
// Linear solves: solver 0 factors the whole K_eff (dense LAPACK dgetrf) once per discrete
// state, as the Python stepper does. Solver 1 factors a base matrix once per dt (the
// rotor's banded part and the housing's diagonal, an envelope LU without pivoting) and
// treats every bearing-to-housing coupling and every active contact or knee as a rank-one
// term (Sherman-Morrison-Woodbury): a new discrete state costs a small capacitance matrix.
// Every solver-1 factorization is checked against K_eff on a test vector and falls back
// to the dense factorization if it is not accurate to round-off.
#ifndef GEARS_KERNEL_RUN_H
#define GEARS_KERNEL_RUN_H

#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "elements.h"
#include "gears_kernel.h"
#include "linalg.h"

namespace gk {

struct State {
  double t = 0.0;
  Vec q, v, a, fn;
  Vec Cv, Kq;        // C v and K q, kept from the step's last residual for the audit
  void resize(int n) {
    q.assign(n, 0.0); v.assign(n, 0.0); a.assign(n, 0.0); fn.assign(n, 0.0);
    Cv.assign(n, 0.0); Kq.assign(n, 0.0);
  }
};

struct Run {
  gk_spec sp;
  int n = 0;
  Csr M, CK, B;
  Csr3 MCK;     // M and the residual's C, K on one pattern
  std::vector<Element> nl;
  std::vector<SigOp> sig;
  std::vector<Slot> slots;          // Woodbury candidates: permanent terms, then tangent slots
  int32_t n_perm = 0;
  int32_t n_state_bits = 0;
  std::vector<double> absM, absC, absK;
  Envelope base_pattern;
  bool use_woodbury = false;

  // the loop
  State cur;
  std::vector<State> pool;          // scratch states for the halving recursion
  int64_t k_next = 1;               // index of the next nominal step
  int64_t total_steps = 0;
  bool started = false, finished = false, failed = false;
  gk_status st{};

  // audit
  double E0 = 0.0, W = 0.0, W_in = 0.0, E_max = 0.0, residual = 0.0, residual_max = 0.0;
  // recorder
  double next_sample = 0.0, next_state = 0.0;
  // stepper
  std::vector<double> floors;
  std::unordered_map<std::string, std::unique_ptr<Factor>> factors;
  std::string last_key;
  Factor *last_factor = nullptr;
  std::vector<std::unique_ptr<DtContext>> contexts;
  int64_t factorizations = 0;
  int32_t dense_fallbacks = 0;

  // scratch
  Vec delta, corr, q1, v1, a1, fc, fn, r, ro, scale, acc, qs, absv, tmp, tmp2, Cv_it, Kq_it, Ma_it,
      dense_tmp;
  std::vector<std::vector<int32_t>> group_rows;
  Vec sample_row;
  std::vector<uint8_t> bits;
  std::vector<double> g_res, g_scale, g_corr, g_delta;
  // step failure details
  int why_kind = 0;
  double why_t1 = 0.0, why_dt = 0.0;

  std::vector<std::vector<int32_t>> row_runs;   // per row id, see Row::runs
  // the step the round-off sizes refer to
  const double *ro_q0 = nullptr, *ro_v0 = nullptr, *ro_a0 = nullptr;
  double ro_dt = 0.0, ro_bdt2 = 1.0, ro_acc_a = 0.0;

  Row row(int32_t r);
  void forces(double t, const double *q, const double *v, double *f_c, double *f_n,
              uint8_t *sbits);
  void gear_errors(const Element &e, const double *q, double &E, double &sp_, double &sg) const;
  void gear_forces(Element &e, const double *q, const double *v, double *f_c, double *f_n,
                   uint8_t *sbits);
  double dense_grad_dot(const Union &u, const double *grad, const double *v);
  double potential(const double *q, const double *Kq);
  double energy(const State &s);
  std::string make_key(double dt) const;
  void active_slots(std::vector<int32_t> &out) const;
  void dense_factor(Factor &f, double dt);
  DtContext *context(double dt);
  bool woodbury_factor(Factor &f, double dt);
  bool verify(Factor &f, double dt);
  Factor *factor(double dt);
  void solve(const Factor &f, double *x);
  void linear_terms(const double *a, const double *v, const double *q, double *Ma, double *Cv,
                    double *Kq);
  double roundoff(int i) const;
  bool above_roundoff(int gi, double level) const;
  int step(const State &s0, double dt, State &s1, int &iters);
  bool advance(const State &s, double dt, int halvings_left, int depth, State &out,
               int64_t &iterations, int64_t &halvings);
  static bool due(double t, double next_t);
  void record(const State &s, int iterations);
  static int bearing_signals(const Row *r, const double *d, bool has_a, const double *q,
                             const double *v, double *out);
  int element_signals(Element &e, double t, const double *q, const double *v, const double *a,
                      double *out);
  double audit(const State &s0, const State &s1);
  void publish();
  int run(double budget);
};

bool build(Run &R, const gk_spec *spec, std::string &err);

}  // namespace gk

#endif
