// GEARS kernel: the partitioned rotor-housing coupling (partitioned.h), operation by
// operation as coupling/partitioned.py PartitionedStepper, so that the exact mode follows
// it bit for bit.

#include "partitioned.h"

#include <algorithm>
#include <cmath>

#include "numeric.h"

namespace gk {

void HeldHousing::predict(const State &s0, double dt, double *delta) const {
  (void)dt;
  std::copy(guess, guess + s0.q.size(), delta);
}

// ----------------------------------------------------------------------- DenseRows
void DenseRows::build(int rows_, int cols_, const double *a_) {
  rows = rows_;
  cols = cols_;
  a = a_;
  ptr.assign(rows + 1, 0);
  col.clear();
  val.clear();
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < cols; ++j) {
      const double x = a[(size_t)i * cols + j];
      if (x != 0.0) {
        col.push_back(j);
        val.push_back(x);
      }
    }
    ptr[i + 1] = (int32_t)col.size();
  }
}

// numpy's (rows, cols) @ (cols,) on a C-ordered array is dgemv('T') on it (numeric.h).
void DenseRows::mul(bool exact, const double *x, double *y) const {
  if (exact && rows > 0 && cols > 0) {
    const int one = 1;
    const double alpha = 1.0, beta = 0.0;
    dgemv_("T", &cols, &rows, &alpha, a, &cols, x, &one, &beta, y, &one, 1);
    return;
  }
  for (int i = 0; i < rows; ++i) {
    double s = 0.0;
    for (int32_t p = ptr[i]; p < ptr[i + 1]; ++p) s += val[p] * x[col[p]];
    y[i] = s;
  }
}

// --------------------------------------------------------------------- Partitioned
void Partitioned::build(Model &model, Newton &newton, const Newmark &newmark,
                        const gk_spec &sp, const std::vector<uint8_t> &rotor_rows) {
  m_ = &model;
  newton_ = &newton;
  sp_ = &sp;
  newmark_ = newmark;
  n_ = model.n;
  nh_ = sp.n_housing_dofs;
  ns_ = sp.n_seat_rows;
  if (nh_ <= 0 || nh_ >= n_ || !sp.housing_dofs)
    throw Refusal("a partitioned coupling needs rotor and housing DOFs");
  H_.assign(sp.housing_dofs, sp.housing_dofs + nh_);
  for (int32_t j = 0; j < nh_; ++j)
    if (H_[j] < 0 || H_[j] >= n_ || (j > 0 && H_[j] <= H_[j - 1]))
      throw Refusal("partitioned coupling: the housing's DOFs out of range or not ascending");
  if (ns_ < 0 || sp.max_interface_iterations < 1 || !(sp.interface_rtol > 0.0))
    throw Refusal("partitioned coupling: bad seat rows or interface settings");
  if (!sp.hb_m || !sp.hb_c || !sp.hb_k || !sp.h_kx || !sp.h_cx || (ns_ > 0 && !sp.seat_s))
    throw Refusal("partitioned coupling: the housing's matrices are missing");
  aitken_ = sp.coupling == GK_COUPLING_AITKEN;
  exact_ = model.exact;
  held_ = std::make_unique<HeldHousing>(newmark_, rotor_rows.data());
  Mb_.build(nh_, nh_, sp.hb_m);
  Cb_.build(nh_, nh_, sp.hb_c);
  Kb_.build(nh_, nh_, sp.hb_k);
  KHX_.build(nh_, n_, sp.h_kx);
  CHX_.build(nh_, n_, sp.h_cx);
  S_.build(ns_, nh_, sp.seat_s);
  diagonal_ = true;
  for (const DenseRows *A : {&Mb_, &Cb_, &Kb_})
    for (int i = 0; i < nh_; ++i)
      for (int32_t p = A->ptr[i]; p < A->ptr[i + 1]; ++p)
        if (A->col[p] != i) diagonal_ = false;
  trial_.resize(n_);
  for (Vec *v : {&delta_}) v->assign(n_, 0.0);
  for (Vec *v : {&F_H_, &d_H_, &r_H_, &tmp_, &tmp2_, &a_c_, &v_c_, &rhs_, &q0_H_, &v0_H_,
                 &a0_H_, &q1_H_, &v1_H_})
    v->assign(nh_, 0.0);
  for (Vec *v : {&r_, &r_prev_, &dr_, &Sd_}) v->assign(std::max(ns_, 1), 0.0);
  lus_.clear();
}

double Partitioned::dot(const double *x, const double *y, int n) const {
  if (exact_) return n > 0 ? blas_dot(n, x, y) : 0.0;
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += x[i] * y[i];
  return s;
}

// The housing's linear Newmark step under F_H (PartitionedStepper._housing_step): its
// increment d_H from s0 over dt.
void Partitioned::housing_step(const double *F_H, const State &s0, double dt, double *d_H) {
  const double b = newmark_.beta(), g = newmark_.gamma();
  const double cM = 1.0 / (b * dt * dt), cC = g / (b * dt);
  HousingLU *lu = nullptr;
  for (HousingLU &x : lus_)
    if (x.dt == dt) lu = &x;
  const int nh = nh_;
  if (!lu) {       // lu_factor(Kb + cC Cb + cM Mb): column-major for LAPACK
    lus_.push_back(HousingLU{dt, Vec((size_t)nh * nh), std::vector<int>(nh, 0)});
    lu = &lus_.back();
    for (int i = 0; i < nh; ++i)
      for (int j = 0; j < nh; ++j) {
        const size_t ij = (size_t)i * nh + j;
        lu->lu[i + (size_t)j * nh] = (sp_->hb_k[ij] + cC * sp_->hb_c[ij]) + cM * sp_->hb_m[ij];
      }
    int info = 0, nn = nh;
    dgetrf_(&nn, &nn, lu->lu.data(), &nn, lu->ipiv.data(), &info);
    ++housing_factorizations;
  }
  for (int i = 0; i < nh; ++i) {      // s0.q[H], s0.v[H], s0.a[H]
    q0_H_[i] = s0.q[H_[i]];
    v0_H_[i] = s0.v[H_[i]];
    a0_H_[i] = s0.a[H_[i]];
  }
  const double *q = q0_H_.data(), *v = v0_H_.data(), *a = a0_H_.data();
  const double c_v = -cM * dt, c_a = 0.5 / b - 1.0;
  for (int i = 0; i < nh; ++i) {
    a_c_[i] = c_v * v[i] - c_a * a[i];
    v_c_[i] = v[i] + dt * ((1.0 - g) * a[i] + g * a_c_[i]);
  }
  Mb_.mul(exact_, a_c_.data(), tmp_.data());
  Cb_.mul(exact_, v_c_.data(), tmp2_.data());
  Kb_.mul(exact_, q, rhs_.data());
  for (int i = 0; i < nh; ++i) d_H[i] = ((F_H[i] - tmp_[i]) - tmp2_[i]) - rhs_[i];
  if (diagonal_ && !exact_) {   // the LU's triangular solves of a diagonal K_eff
    for (int i = 0; i < nh; ++i) d_H[i] = d_H[i] / lu->lu[i + (size_t)i * nh];
    return;
  }
  int info = 0, nn = nh, one = 1;
  dgetrs_("N", &nn, &one, lu->lu.data(), &nn, lu->ipiv.data(), d_H, &nn, &info, 1);
}

// np.abs(x).max(initial=0.0): NaN when any entry is
static double max_abs(const Vec &x, int n) {
  double m = 0.0;
  for (int i = 0; i < n; ++i) {
    const double a = std::fabs(x[i]);
    if (std::isnan(a)) return a;
    m = std::max(m, a);
  }
  return m;
}

int Partitioned::step(const State &s0, double dt, State &s1, int &iters) {
  const double t1 = s0.t + dt;
  const int nh = nh_, ns = ns_;
  sub = GK_SUBSTEP_STEP;
  failed_interface = false;
  newmark_.predict(s0, dt, delta_.data());
  double w = aitken_ ? sp_->aitken_initial : 1.0;
  bool have_prev = false;
  int newton_its = 0, k = 0;
  exchanges = 0;
  first = last = 0.0;
  for (k = 1; k <= sp_->max_interface_iterations; ++k) {
    // 1. the rotor with the seats held at the guess
    held_->guess = delta_.data();
    int it = 0;
    const int r = newton_->solve(*held_, s0, dt, trial_, it);
    if (r != Newton::CONVERGED) {
      sub = GK_SUBSTEP_ROTOR;
      return r;
    }
    newton_its += it;
    delta_ = newton_->delta();
    // 2. the bearings' forces on the housing's rows
    const double *fc = newton_->fc().data(), *fn = newton_->fn().data();
    if (exact_) {     // PartitionedStepper._seat_forces
      KHX_.mul(true, newton_->q1().data(), tmp_.data());
      CHX_.mul(true, newton_->v1().data(), tmp2_.data());
      for (int i = 0; i < nh; ++i)
        F_H_[i] = ((fc[H_[i]] + fn[H_[i]]) - tmp_[i]) - tmp2_[i];
    } else {
      // The same forces from the last residual's K q1 and C v1 (every row's): K_HX q1 is
      // (K q1)_H less the housing's own K_b q1_H, and K_HX is dense (each seat's row
      // spans all the modes) where K_b is nearly diagonal.
      const double *Kq = newton_->Kq().data(), *Cv = newton_->Cv().data();
      for (int i = 0; i < nh; ++i) {
        q1_H_[i] = newton_->q1()[H_[i]];
        v1_H_[i] = newton_->v1()[H_[i]];
      }
      Kb_.mul(false, q1_H_.data(), tmp_.data());
      Cb_.mul(false, v1_H_.data(), tmp2_.data());
      for (int i = 0; i < nh; ++i)
        F_H_[i] = (fc[H_[i]] + fn[H_[i]]) - (Kq[H_[i]] - tmp_[i]) - (Cv[H_[i]] - tmp2_[i]);
    }
    // 3. the housing's step; 4. the seat-motion residual
    housing_step(F_H_.data(), s0, dt, d_H_.data());
    for (int i = 0; i < nh; ++i) r_H_[i] = d_H_[i] - delta_[H_[i]];
    S_.mul(exact_, r_H_.data(), r_.data());
    const double size = max_abs(r_, ns);
    if (k == 1) first = size;
    last = size;
    exchanges = k;
    if (!std::isfinite(size)) break;
    S_.mul(exact_, d_H_.data(), Sd_.data());
    if (size <= sp_->interface_rtol * max_abs(Sd_, ns)) {
      for (int i = 0; i < nh; ++i) delta_[H_[i]] = d_H_[i];
      s1.bits.resize(m_->n_state_bits);
      newmark_.kinematics(s0, dt, delta_.data(), s1.q.data(), s1.v.data(), s1.a.data());
      m_->forces(t1, s1.q.data(), s1.v.data(), s1.fc.data(), s1.fn.data(), s1.bits.data());
      m_->linear_terms(s1.a.data(), s1.v.data(), s1.q.data(), trial_.a.data(), s1.Cv.data(),
                       s1.Kq.data());
      s1.t = t1;
      interface_exchanges += k;
      max_exchanges = std::max(max_exchanges, k);
      ++steps_taken;
      iters = newton_its;
      return Newton::CONVERGED;
    }
    if (aitken_ && have_prev) {
      for (int i = 0; i < ns; ++i) dr_[i] = r_[i] - r_prev_[i];
      const double denom = dot(dr_.data(), dr_.data(), ns);
      if (denom > 0.0) w = -w * dot(r_prev_.data(), dr_.data(), ns) / denom;
    }
    for (int i = 0; i < nh; ++i) delta_[H_[i]] = delta_[H_[i]] + w * r_H_[i];
    std::copy(r_.begin(), r_.begin() + ns, r_prev_.begin());
    have_prev = true;
    if (size > 1e8 * std::max(first, 1e-300) && k > 2) break;   // plainly diverging
  }
  failed_interface = true;
  return Newton::INTERFACE;
}

}  // namespace gk
