// GEARS kernel: the partitioned rotor-housing coupling (partitioned.cpp), a transcription of
// coupling/partitioned.py PartitionedStepper (docs/numerics.md, "Rotor-housing coupling").
//
// One step is a Dirichlet-Neumann exchange, repeated until the seat motion converges:
//   1. the rotor's Newmark step by the Newton core on the rotor's rows R (every DOF but the
//      housing's with mass, H), with the housing's increment held at the current guess
//      Delta_H (a factor of K_eff[R, R]);
//   2. the bearings' forces on the housing's rows, F_H = (f_c + f_n)_H - K_HX q1 - C_HX v1;
//   3. the housing's own linear Newmark step under F_H: Delta_H~;
//   4. the seat-motion residual r = S (Delta_H~ - Delta_H) [m].
// It stops when max|r| <= interface_rtol max|S Delta_H~|; the next guess is
// Delta_H + w (Delta_H~ - Delta_H), w = 1 (fixed-point) or Aitken's
// w_k+1 = -w_k r_k . (r_k+1 - r_k) / |r_k+1 - r_k|^2 from aitken_initial.
#ifndef GEARS_KERNEL_PARTITIONED_H
#define GEARS_KERNEL_PARTITIONED_H

#include <cstdint>
#include <memory>
#include <vector>

#include "gears_kernel.h"
#include "model.h"
#include "step.h"

namespace gk {

// The rotor's step with the housing's rows held: Newmark's hooks, its predictor the
// exchange's current guess of the whole increment, its factor K_eff[R, R] (TAG_ROTOR).
class HeldHousing final : public Scheme {
 public:
  HeldHousing(const Newmark &newmark, const uint8_t *rows) : newmark_(newmark), rows_(rows) {}
  const double *guess = nullptr;     // the increment the iteration starts from (n)
  FactorTag tag() const override { return TAG_ROTOR; }
  void predict(const State &s0, double dt, double *delta) const override;
  void kinematics(const State &s0, double dt, const double *delta, double *q1, double *v1,
                  double *a1) const override {
    newmark_.kinematics(s0, dt, delta, q1, v1, a1);
  }
  Coefficients matrix(double dt) const override { return newmark_.matrix(dt); }
  void sizes(const State &s0, double dt, const double *delta, const double *v1,
             const Sizes &out) const override {
    newmark_.sizes(s0, dt, delta, v1, out);
  }
  const uint8_t *solved_rows() const override { return rows_; }

 private:
  Newmark newmark_;
  const uint8_t *rows_;            // 1 on R
};

// A dense row-major matrix (rows x cols) and its nonzeros by rows: the exact mode multiplies
// with BLAS dgemv as numpy does, the fast mode with the nonzeros only (the housing's block is
// diagonal but for the seats' static corrections, K_HX and C_HX have the bearings' entries).
struct DenseRows {
  int rows = 0, cols = 0;
  const double *a = nullptr;
  std::vector<int32_t> ptr, col;
  Vec val;
  void build(int rows_, int cols_, const double *a_);
  // y = A x
  void mul(bool exact, const double *x, double *y) const;
};

class Partitioned {
 public:
  // `rotor_rows`: 1 on R (LinearSolver::rotor_rows), kept by reference
  void build(Model &model, Newton &newton, const Newmark &newmark, const gk_spec &sp,
             const std::vector<uint8_t> &rotor_rows);
  // One step from s0 over dt into s1 (PartitionedStepper.step): Newton's outcome, or
  // Newton::INTERFACE when the exchanges did not converge (failed_interface, exchanges,
  // first, last); iters the Newton iterations over all exchanges.
  int step(const State &s0, double dt, State &s1, int &iters);
  // the last failure: the rotor's Newton (sub = GK_SUBSTEP_ROTOR) or the interface
  int sub = GK_SUBSTEP_STEP;
  bool failed_interface = false;
  int exchanges = 0;
  double first = 0.0, last = 0.0;
  // over the accepted steps (PartitionedStepper.extra_stats)
  int64_t interface_exchanges = 0, steps_taken = 0;
  int32_t max_exchanges = 0;
  int64_t housing_factorizations = 0;

 private:
  void housing_step(const double *F_H, const State &s0, double dt, double *d_H);
  double dot(const double *x, const double *y, int n) const;

  Model *m_ = nullptr;
  Newton *newton_ = nullptr;
  const gk_spec *sp_ = nullptr;
  Newmark newmark_;
  std::unique_ptr<HeldHousing> held_;
  int n_ = 0, nh_ = 0, ns_ = 0;
  std::vector<int32_t> H_;          // the housing's DOFs with mass, ascending
  bool aitken_ = false, exact_ = false;
  DenseRows Mb_, Cb_, Kb_, KHX_, CHX_, S_;
  // the housing's K_eff = K_b + cC C_b + cM M_b, LU per dt (PartitionedStepper._housing_lu)
  struct HousingLU {
    double dt;
    Vec lu;
    std::vector<int> ipiv;
  };
  std::vector<HousingLU> lus_;
  bool diagonal_ = false;           // K_b, C_b, M_b diagonal: the fast mode divides
  State trial_;
  Vec delta_, F_H_, d_H_, r_H_, r_, r_prev_, dr_, Sd_, tmp_, tmp2_, a_c_, v_c_, rhs_;
  Vec q0_H_, v0_H_, a0_H_, q1_H_, v1_H_;
};

}  // namespace gk

#endif
