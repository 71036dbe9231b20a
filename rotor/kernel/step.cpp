// GEARS kernel: the step (step.h): Newmark's hooks, the Newton iteration, the halving and
// the energy audit.

#include "step.h"

#include <algorithm>
#include <cmath>

namespace gk {

// ------------------------------------------------------------------------- Newmark
void Newmark::predict(const State &s0, double dt, double *delta) const {
  const double half_dt2 = 0.5 * dt * dt;
  const double *v0 = s0.v.data(), *a0 = s0.a.data();
  const int n = (int)s0.q.size();
  for (int i = 0; i < n; ++i) delta[i] = dt * v0[i] + half_dt2 * a0[i];
}

void Newmark::kinematics(const State &s0, double dt, const double *delta, double *q1,
                         double *v1, double *a1) const {
  const double b = beta_, g = gamma_;
  const double bdt2 = b * dt * dt;
  const double c_a = 0.5 / b - 1.0;
  const double *q0 = s0.q.data(), *v0 = s0.v.data(), *a0 = s0.a.data();
  const int n = (int)s0.q.size();
  for (int i = 0; i < n; ++i) {
    q1[i] = q0[i] + delta[i];
    a1[i] = (delta[i] - dt * v0[i]) / bdt2 - c_a * a0[i];
    v1[i] = v0[i] + dt * ((1.0 - g) * a0[i] + g * a1[i]);
  }
}

Coefficients Newmark::matrix(double dt) const {
  Coefficients co;
  co.cK = 1.0;
  co.cC = gamma_ / (beta_ * dt);
  co.cM = 1.0 / (beta_ * dt * dt);
  return co;
}

RoundoffSizes Newmark::roundoff(double dt) const {
  RoundoffSizes s;
  s.acc_v = dt;
  s.acc_den = beta_ * dt * dt;
  s.acc_a = 0.5 / beta_;
  return s;
}

// -------------------------------------------------------------------------- Newton
static bool all_finite(const Vec &x) {
  for (double xi : x)
    if (!std::isfinite(xi)) return false;
  return true;
}

void Newton::build(Model &model, LinearSolver &solver, const gk_spec &sp) {
  m_ = &model;
  solver_ = &solver;
  sp_ = &sp;
  n_ = model.n;
  bits_.assign(model.n_state_bits, 0);
  floors_.assign(model.n_groups, 0.0);
  for (Vec *v : {&delta_, &corr_, &q1_, &v1_, &a1_, &fc_, &fn_, &r_, &Ma_, &Cv_, &Kq_, &ro_,
                 &acc_, &qs_, &absv_, &tmp_, &tmp2_})
    v->assign(n_, 0.0);
  for (auto *g : {&g_res_, &g_scale_, &g_corr_, &g_delta_}) g->assign(model.n_groups, 0.0);
}

int Newton::solve(const Scheme &scheme, const State &s0, double dt, State &s1, int &iters) {
  const double t1 = s0.t + dt;
  s0_ = &s0;
  sizes_ = scheme.roundoff(dt);
  const Coefficients co = scheme.matrix(dt);
  scheme.predict(s0, dt, delta_.data());
  bool have_corr = false;
  for (int it = 0; it <= sp_->max_iterations; ++it) {
    if (!all_finite(delta_)) {
      why_kind = NON_FINITE_ITERATE; why_t1 = t1; why_dt = dt;
      return NON_FINITE_ITERATE;
    }
    iterate(scheme, s0, dt);
    if (!residual(t1, have_corr)) {
      why_kind = NON_FINITE; why_t1 = t1; why_dt = dt;
      return NON_FINITE;
    }
    if (converged(have_corr)) {
      accept(t1, s1);
      iters = it;
      return CONVERGED;
    }
    if (it == sp_->max_iterations) break;
    const Factor &f = solver_->factor(dt, co, bits_);
    for (int i = 0; i < n_; ++i) corr_[i] = r_[i];
    solver_->solve(f, corr_.data());
    for (int i = 0; i < n_; ++i) delta_[i] = delta_[i] + corr_[i];
    have_corr = true;
  }
  why_kind = NO_CONVERGENCE; why_t1 = t1; why_dt = dt;
  return NO_CONVERGENCE;
}

// q1, v1, a1 of the iterate, and in the exact mode the sizes of the residual's terms.
void Newton::iterate(const Scheme &scheme, const State &s0, double dt) {
  scheme.kinematics(s0, dt, delta_.data(), q1_.data(), v1_.data(), a1_.data());
  if (!m_->exact) return;
  const double *q0 = s0.q.data(), *v0 = s0.v.data(), *a0 = s0.a.data();
  const RoundoffSizes &z = sizes_;
  for (int i = 0; i < n_; ++i) {
    acc_[i] = (std::fabs(delta_[i]) + z.acc_v * std::fabs(v0[i])) / z.acc_den +
              z.acc_a * std::fabs(a0[i]);
    qs_[i] = std::fabs(q0[i]) + std::fabs(delta_[i]);
    absv_[i] = std::fabs(v1_[i]);
  }
}

// The unbalanced force r of the iterate, and per DOF group its largest entry, the largest
// force term, and (after a correction) the largest correction and increment. False when r
// is not finite.
bool Newton::residual(double t1, bool have_corr) {
  const gk_spec &sp = *sp_;
  const int n = n_;
  m_->forces(t1, q1_.data(), v1_.data(), fc_.data(), fn_.data(), bits_.data());
  m_->linear_terms(a1_.data(), v1_.data(), q1_.data(), Ma_.data(), Cv_.data(), Kq_.data());
  if (m_->exact) {
    // 64 eps (|M| @ acc + |C| @ |v1| + |K| @ q_size), as numpy evaluates it
    blas_mv(n, sp.dense_am, acc_.data(), ro_.data());
    blas_mv(n, sp.dense_ac, absv_.data(), tmp_.data());
    blas_mv(n, sp.dense_ak, qs_.data(), tmp2_.data());
    for (int i = 0; i < n; ++i) ro_[i] = 64 * EPS * (ro_[i] + tmp_[i] + tmp2_[i]);
  }
  bool finite = true;
  for (int gi = 0; gi < m_->n_groups; ++gi) {
    g_res_[gi] = 0.0; g_scale_[gi] = 0.0; g_corr_[gi] = 0.0; g_delta_[gi] = 0.0;
  }
  for (int i = 0; i < n; ++i) {
    const double Ma = Ma_[i], Cv = Cv_[i], Kq = Kq_[i];
    double ri = fc_[i] + fn_[i] - Ma - Cv - Kq;
    if (!std::isfinite(ri)) finite = false;
    r_[i] = ri;
    double sc = std::max(std::max(std::max(std::fabs(fc_[i]), std::fabs(fn_[i])),
                                  std::max(std::fabs(Ma), std::fabs(Cv))), std::fabs(Kq));
    int gi = sp.group[i];
    g_res_[gi] = std::max(g_res_[gi], std::fabs(ri));     // before the round-off floor
    if (sc > g_scale_[gi]) g_scale_[gi] = sc;
    if (have_corr) {
      g_corr_[gi] = std::max(g_corr_[gi], std::fabs(corr_[i]));
      g_delta_[gi] = std::max(g_delta_[gi], std::fabs(delta_[i]));
    }
  }
  return finite;
}

// The relative test per DOF group (NewmarkStepper._converged). A residual entry at or
// below its round-off level counts as zero; that level is computed only for the entries
// that could decide the test (above 1e-3 of the tolerance), which gives the same answer as
// flooring every entry first.
bool Newton::converged(bool have_corr) const {
  const double rtol = sp_->rtol;
  for (int gi = 0; gi < m_->n_groups; ++gi) {
    double s = g_scale_[gi];
    double fl = std::max(floors_[gi], 1e-6 * s);
    double tol = rtol * std::max(s, fl) + 1e-300;
    if (g_res_[gi] > tol && above_roundoff(gi, tol)) return false;
    if (have_corr && g_corr_[gi] > rtol * g_delta_[gi] && g_res_[gi] > 1e-3 * tol &&
        above_roundoff(gi, 1e-3 * tol))
      return false;
  }
  return true;
}

// The converged iterate as s1; the groups' force levels raise their floors (only accepted
// states do: a diverging iterate must not loosen the test).
void Newton::accept(double t1, State &s1) {
  for (int gi = 0; gi < m_->n_groups; ++gi)
    floors_[gi] = std::max(floors_[gi], 1e-6 * g_scale_[gi]);
  s1.t = t1;
  s1.q = q1_;
  s1.v = v1_;
  s1.a = a1_;
  s1.fn = fn_;
  s1.Cv = Cv_;
  s1.Kq = Kq_;
}

// Round-off level of residual entry i (NewmarkStepper._roundoff): 64 eps times the size
// of the terms before they cancel, |M| acc + |C| |v1| + |K| (|q0| + |delta|), with the
// whole matrices' entries, formed here entry by entry from the step's state.
double Newton::roundoff(int i) const {
  if (m_->exact) return ro_[i];
  const Model &m = *m_;
  const double *q0 = s0_->q.data(), *v0 = s0_->v.data(), *a0 = s0_->a.data();
  const RoundoffSizes &z = sizes_;
  double rM = 0.0, rC = 0.0, rK = 0.0;
  for (int32_t p = m.M.ptr[i]; p < m.M.ptr[i + 1]; ++p) {
    const int32_t j = m.M.col[p];
    const double acc_j = (std::fabs(delta_[j]) + z.acc_v * std::fabs(v0[j])) / z.acc_den +
                         z.acc_a * std::fabs(a0[j]);
    rM += m.absM[p] * acc_j;
  }
  for (int32_t p = m.CK.ptr[i]; p < m.CK.ptr[i + 1]; ++p) {
    const int32_t j = m.CK.col[p];
    rC += m.absC[p] * std::fabs(v1_[j]);
    rK += m.absK[p] * (std::fabs(q0[j]) + std::fabs(delta_[j]));
  }
  return 64 * EPS * (rM + rC + rK);
}

// Whether an entry of group gi above ``level`` stays above its round-off level.
bool Newton::above_roundoff(int gi, double level) const {
  for (int32_t i : m_->group_rows[gi]) {
    const double ar = std::fabs(r_[i]);
    if (ar > level && ar > roundoff(i)) return true;
  }
  return false;
}

// ------------------------------------------------------------------------- halving
void Stepper::build(Model &model, LinearSolver &solver, const gk_spec &sp) {
  scheme_ = Newmark(sp.beta, sp.gamma);
  newton_.build(model, solver, sp);
  pool_.resize(sp.max_halvings + 2);
  for (State &s : pool_) s.resize(model.n);
}

bool Stepper::advance(const State &s, double dt, int halvings_left, int depth, State &out,
                      int64_t &iterations, int64_t &halvings) {
  int its = 0;
  if (newton_.solve(scheme_, s, dt, out, its) == Newton::CONVERGED) {
    iterations += its;
    return true;
  }
  if (halvings_left == 0) {
    failure.t = s.t;
    failure.dt = dt;
    failure.depth = depth;
    failure.why_kind = newton_.why_kind;
    failure.why_t1 = newton_.why_t1;
    failure.why_dt = newton_.why_dt;
    return false;
  }
  ++halvings;
  double half = 0.5 * dt;
  State &mid = pool_[depth];
  if (!advance(s, half, halvings_left - 1, depth + 1, mid, iterations, halvings)) return false;
  return advance(mid, half, halvings_left - 1, depth + 1, out, iterations, halvings);
}

// ---------------------------------------------------------------------- the audit
void EnergyAudit::start(Model &model, const State &s0) {
  m_ = &model;
  g_.assign(model.n, 0.0);
  dq_.assign(model.n, 0.0);
  E0 = model.energy(s0);
  E_max = std::fabs(E0);
}

double EnergyAudit::update(const State &s0, const State &s1) {
  const int n = m_->n;
  double dW = 0.0;
  if (m_->exact) {
    for (int i = 0; i < n; ++i) {
      double g0 = s0.fn[i] - s0.Cv[i], g1 = s1.fn[i] - s1.Cv[i];
      g_[i] = 0.5 * (g0 + g1);
      dq_[i] = s1.q[i] - s0.q[i];
    }
    dW = blas_dot(n, g_.data(), dq_.data());
  } else {
    for (int i = 0; i < n; ++i) {
      double g0 = s0.fn[i] - s0.Cv[i], g1 = s1.fn[i] - s1.Cv[i];
      dW += 0.5 * (g0 + g1) * (s1.q[i] - s0.q[i]);
    }
  }
  W += dW;
  W_in += std::max(dW, 0.0);
  double E = m_->energy(s1);
  E_max = std::max(E_max, std::fabs(E));
  residual = E - E0 - W;
  residual_max = std::max(residual_max, std::fabs(residual));
  return E;
}

double EnergyAudit::budget() const { return std::fabs(E0) + W_in; }

}  // namespace gk
