// GEARS kernel: the step (step.h): the schemes' hooks (Newmark, generalized-alpha, Bathe's
// backward-Euler sub-step), the Newton iteration, the halving and the energy audit.

#include "step.h"

#include <algorithm>
#include <cmath>

#include "events.h"
#include "partitioned.h"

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

// NewmarkStepper._roundoff: |a| from the increment, |v1|, and |q0| + |delta| rather than
// |q1| (q0 + delta carries eps |q0| even when it cancels).
void Newmark::sizes(const State &s0, double dt, const double *delta, const double *v1,
                    const Sizes &out) const {
  const double bdt2 = beta_ * dt * dt, c_a = 0.5 / beta_;
  const double *q0 = s0.q.data(), *v0 = s0.v.data(), *a0 = s0.a.data();
  const int n = (int)s0.q.size();
  for (int i = 0; i < n; ++i) {
    out.acc[i] = (std::fabs(delta[i]) + dt * std::fabs(v0[i])) / bdt2 + c_a * std::fabs(a0[i]);
    out.vel[i] = std::fabs(v1[i]);
    out.pos[i] = std::fabs(q0[i]) + std::fabs(delta[i]);
  }
}

// ---------------------------------------------------------------- generalized-alpha
// generalized_alpha.py alpha_parameters, term by term.
GeneralizedAlpha::GeneralizedAlpha(double rho_inf) {
  am = (2.0 * rho_inf - 1.0) / (rho_inf + 1.0);
  af = rho_inf / (rho_inf + 1.0);
  gamma = 0.5 - am + af;
  // Python's x ** 2 is libm's pow, which is not always x * x (it rounds within 0.52 ulp):
  // calling pow itself (an exponent the compiler cannot fold) keeps beta the reference's.
  volatile double two = 2.0;
  beta = 0.25 * std::pow(1.0 - am + af, (double)two);
  newmark_ = Newmark(beta, gamma);
  const double w[5] = {1.0 - af, 1.0 - af, 1.0 - am, 1.0 - af, 1.0 - af};
  for (int k = 0; k < 5; ++k) balance_.w[k] = w[k];
}

void GeneralizedAlpha::pose(Model &model, const State &s0) {
  const int n = (int)s0.q.size();
  Ma0_.resize(n);
  for (Vec &x : balance_.old) x.resize(n);
  model.mass_term(s0.a.data(), Ma0_.data());
  double *fc0 = balance_.old[0].data(), *fn0 = balance_.old[1].data(),
         *Ma0 = balance_.old[2].data(), *Cv0 = balance_.old[3].data(),
         *Kq0 = balance_.old[4].data();
  for (int i = 0; i < n; ++i) {
    fc0[i] = af * s0.fc[i];
    fn0[i] = af * s0.fn[i];
    Ma0[i] = am * Ma0_[i];
    Cv0[i] = af * s0.Cv[i];       // C v0 and K q0 as the step that made s0 formed them
    Kq0[i] = af * s0.Kq[i];
  }
}

void GeneralizedAlpha::predict(const State &s0, double dt, double *delta) const {
  newmark_.predict(s0, dt, delta);
}

void GeneralizedAlpha::kinematics(const State &s0, double dt, const double *delta,
                                  double *q1, double *v1, double *a1) const {
  newmark_.kinematics(s0, dt, delta, q1, v1, a1);
}

Coefficients GeneralizedAlpha::matrix(double dt) const {
  Coefficients co;
  co.cK = 1.0 - af;
  co.cC = (1.0 - af) * gamma / (beta * dt);
  co.cM = (1.0 - am) / (beta * dt * dt);
  return co;
}

// GeneralizedAlphaStepper._roundoff: Newmark's sizes with the alpha weights.
void GeneralizedAlpha::sizes(const State &s0, double dt, const double *delta,
                             const double *v1, const Sizes &out) const {
  const double bdt2 = beta * dt * dt, w_m = 1.0 - am, w_f = 1.0 - af;
  const double c_a = (1.0 - am) * std::fabs(0.5 / beta - 1.0) + std::fabs(am);
  const double *q0 = s0.q.data(), *v0 = s0.v.data(), *a0 = s0.a.data();
  const int n = (int)s0.q.size();
  for (int i = 0; i < n; ++i) {
    out.acc[i] = w_m * (std::fabs(delta[i]) + dt * std::fabs(v0[i])) / bdt2 +
                 c_a * std::fabs(a0[i]);
    out.vel[i] = w_f * std::fabs(v1[i]) + af * std::fabs(v0[i]);
    out.pos[i] = std::fabs(q0[i]) + w_f * std::fabs(delta[i]);
  }
}

// ------------------------------------------------ Bathe's three-point backward Euler
void BackwardEuler3::predict(const State &s0, double dt, double *delta) const {
  const double h = 0.5 * dt, half_h2 = 0.5 * h * h;
  const double *vh = half->v.data(), *ah = half->a.data();
  const int n = (int)s0.q.size();
  for (int i = 0; i < n; ++i) delta[i] = h * vh[i] + half_h2 * ah[i];
}

void BackwardEuler3::kinematics(const State &s0, double dt, const double *delta, double *q1,
                                double *v1, double *a1) const {
  const double *q0 = s0.q.data(), *v0 = s0.v.data();
  const double *qh = half->q.data(), *vh = half->v.data();
  const int n = (int)s0.q.size();
  for (int i = 0; i < n; ++i) {
    q1[i] = qh[i] + delta[i];
    // 3 delta - (q_h - q0) is q0 - 4 q_h + 3 q1 with round-off at the step's size
    v1[i] = (3.0 * delta[i] - (qh[i] - q0[i])) / dt;
    a1[i] = (v0[i] - 4.0 * vh[i] + 3.0 * v1[i]) / dt;
  }
}

Coefficients BackwardEuler3::matrix(double dt) const {
  Coefficients co;
  co.cK = 1.0;
  co.cC = 3.0 / dt;
  co.cM = 9.0 / (dt * dt);
  return co;
}

void BackwardEuler3::sizes(const State &s0, double dt, const double *delta, const double *v1,
                           const Sizes &out) const {
  const double *q0 = s0.q.data(), *v0 = s0.v.data();
  const double *qh = half->q.data(), *vh = half->v.data();
  const int n = (int)s0.q.size();
  for (int i = 0; i < n; ++i) {
    const double vel = (3.0 * std::fabs(delta[i]) + std::fabs(qh[i] - q0[i])) / dt;
    out.vel[i] = vel;
    out.acc[i] = (std::fabs(v0[i]) + 4.0 * std::fabs(vh[i]) + 3.0 * vel) / dt;
    out.pos[i] = std::fabs(qh[i]) + std::fabs(delta[i]);
  }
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
  for (Vec *v : {&delta_, &corr_, &q1_, &v1_, &a1_, &fc_, &fn_, &r_, &Ma_, &Cv_, &Kq_, &acc_,
                 &vel_, &pos_, &ro_, &tmp_, &tmp2_})
    v->assign(n_, 0.0);
  for (Vec &v : tw_) v.assign(n_, 0.0);
  for (auto *g : {&g_res_, &g_scale_, &g_corr_, &g_delta_}) g->assign(model.n_groups, 0.0);
  for (Vec *v : {&xr_, &fc_on_, &fn_on_, &a_on_, &rhs_, &abs1_, &abs2_}) v->assign(n_, 0.0);
  bits_on_.assign(model.n_state_bits, 0);
  m_lu_built_ = false;
}

int Newton::solve(const Scheme &scheme, const State &s0, double dt, State &s1, int &iters,
                  const int8_t *held, bool keep_factor) {
  held_ = held;
  keep_factor_ = keep_factor;
  used_.clear();
  const int r = newton(scheme, s0, dt, s1, iters);
  // NewtonCore.solve's finally: the keys used are popped, also those cached before
  for (const auto &bits : used_) solver_->drop(scheme.tag(), dt, bits);
  held_ = nullptr;
  return r;
}

int Newton::newton(const Scheme &scheme, const State &s0, double dt, State &s1, int &iters) {
  const double t1 = s0.t + dt;
  scheme_ = &scheme;
  s0_ = &s0;
  dt_ = dt;
  rows_ = scheme.solved_rows();
  // the residual's terms: the iterate's own, or weighed with the old state's (a balance)
  balance_ = scheme.balance();
  const double *own[5] = {fc_.data(), fn_.data(), Ma_.data(), Cv_.data(), Kq_.data()};
  for (int k = 0; k < 5; ++k) terms_[k] = balance_ ? tw_[k].data() : own[k];
  const Coefficients co = scheme.matrix(dt);
  const FactorTag tag = scheme.tag();
  scheme.predict(s0, dt, delta_.data());
  bool have_corr = false;
  hold_ = false;
  switched = false;
  history_.clear();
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
    if (converged(have_corr) && (!hold_ || on_surface())) {
      if (hold_ && !loads_ok()) {
        why_kind = NO_REGIME; why_t1 = t1; why_dt = dt;
        return NO_REGIME;
      }
      accept(t1, s1);
      if (hold_) restart(s0, s1);
      iters = it;
      return CONVERGED;
    }
    if (it == sp_->max_iterations) break;
    history_.push_back(bits_);
    if (!hold_ && cycles() && start_hold()) continue;   // the same iterate, held
    if (!keep_factor_ && (used_.empty() || used_.back() != bits_)) used_.push_back(bits_);
    const Factor &f = solver_->factor(tag, dt, co, bits_);
    if (hold_) {
      hold_correct(f, co.cK);
    } else {
      for (int i = 0; i < n_; ++i) corr_[i] = r_[i];
      solver_->solve(f, corr_.data());
    }
    for (int i = 0; i < n_; ++i) delta_[i] = delta_[i] + corr_[i];
    have_corr = true;
  }
  why_kind = NO_CONVERGENCE; why_t1 = t1; why_dt = dt;
  return NO_CONVERGENCE;
}

// ------------------------------------------------------- a step on a switching surface
// The discrete states of the last four iterates alternate A B A B (newton.py _cycles).
bool Newton::cycles() const {
  const size_t k = history_.size();
  if (k < 4) return false;
  const auto &a = history_[k - 4], &b = history_[k - 3], &c = history_[k - 2],
             &d = history_[k - 1];
  return a == c && b == d && a != b;
}

// SurfaceHold.of: every element whose state differs between A and B must have a surface at
// each differing bit; it is held: off there, its other bits at A's, and on past the surface.
bool Newton::start_hold() {
  const auto &a = history_[history_.size() - 2], &b = history_[history_.size() - 1];
  const int nb = m_->n_state_bits;
  mode_held_.assign(nb, -1);
  mode_on_.assign(nb, -1);
  surf_.clear();
  for (int bit = 0; bit < nb; ++bit) {
    if (a[bit] == b[bit]) continue;
    const int k = m_->bit_owner[bit];
    const Element &e = *m_->elements[k];
    const int own = bit - e.state_off;
    double g, hi;
    if (!e.surface(own, q1_.data(), v1_.data(), g, tmp_.data(), tmp2_.data(), hi, m_->ws))
      return false;
    surf_.emplace_back(k, own);
  }
  if (surf_.empty()) return false;
  for (const auto &p : surf_) {
    const Element &e = *m_->elements[p.first];
    for (int i = 0; i < e.state_bits; ++i) {
      const int bit = e.state_off + i;
      const bool flips = a[bit] != b[bit];
      mode_held_[bit] = flips ? 0 : (int8_t)a[bit];
      mode_on_[bit] = flips ? 1 : (int8_t)a[bit];
    }
  }
  const size_t k = surf_.size();
  lam_.assign(k, 0.0);
  g_.assign(k, 0.0);
  hi_.assign(k, 0.0);
  W_.assign(k, Vec(n_, 0.0));
  N_.assign(k, Vec(n_, 0.0));
  Xn_.assign(k, Vec(n_, 0.0));
  hold_ = true;
  return true;
}

// The held switches' surface rows at (q, v) (SurfaceHold._surface_rows).
void Newton::surface_rows(const double *q, const double *v) {
  for (size_t j = 0; j < surf_.size(); ++j) {
    const Element &e = *m_->elements[surf_[j].first];
    e.surface(surf_[j].second, q, v, g_[j], W_[j].data(), N_[j].data(), hi_[j], m_->ws);
  }
}

// x . y over the n DOFs: BLAS ddot in the exact mode, as numpy's 1-D @ 1-D.
double Newton::dot(const double *x, const double *y) const {
  if (m_->exact) return blas_dot(n_, x, y);
  double s = 0.0;
  for (int i = 0; i < n_; ++i) s += x[i] * y[i];
  return s;
}

// g(q1) = 0 to the step's tolerance (SurfaceHold.on_surface).
bool Newton::on_surface() const {
  Vec &aw = const_cast<Vec &>(abs1_), &ax = const_cast<Vec &>(abs2_);
  for (size_t j = 0; j < surf_.size(); ++j) {
    for (int i = 0; i < n_; ++i) { aw[i] = std::fabs(W_[j][i]); ax[i] = std::fabs(delta_[i]); }
    const double size = dot(aw.data(), ax.data());
    for (int i = 0; i < n_; ++i) ax[i] = std::fabs(q1_[i]);
    const double eps = 64 * EPS * dot(aw.data(), ax.data());
    if (!(std::fabs(g_[j]) <= sp_->rtol * size + eps)) return false;
  }
  return true;
}

// The correction of the increment and of the loads by the Schur complement on the held
// regime's factors (SurfaceHold.correct): corr_ = x_r + X_n d_lambda.
void Newton::hold_correct(const Factor &f, double cK) {
  const size_t k = surf_.size();
  for (int i = 0; i < n_; ++i) xr_[i] = r_[i];
  solver_->solve(f, xr_.data());
  for (size_t j = 0; j < k; ++j) {
    for (int i = 0; i < n_; ++i) Xn_[j][i] = cK * N_[j][i];
    solver_->solve(f, Xn_[j].data());
  }
  double S[2][2] = {{0.0, 0.0}, {0.0, 0.0}}, b[2] = {0.0, 0.0}, dl[2] = {0.0, 0.0};
  for (size_t i = 0; i < k; ++i) {
    for (size_t l = 0; l < k; ++l) S[i][l] = dot(W_[i].data(), Xn_[l].data());
    b[i] = g_[i] + dot(W_[i].data(), xr_.data());
  }
  if (k == 1) {
    dl[0] = -b[0] / S[0][0];
  } else {            // two flanks at once (LU with partial pivoting, as LAPACK's gesv)
    int p = std::fabs(S[1][0]) > std::fabs(S[0][0]) ? 1 : 0, o = 1 - p;
    double l10 = S[o][0] / S[p][0];
    double u11 = S[o][1] - l10 * S[p][1];
    double y1 = b[o] - l10 * b[p];
    double x1 = y1 / u11, x0 = (b[p] - S[p][1] * x1) / S[p][0];
    dl[0] = -x0;
    dl[1] = -x1;
  }
  for (size_t j = 0; j < k; ++j) lam_[j] = lam_[j] + dl[j];
  for (int i = 0; i < n_; ++i) corr_[i] = xr_[i];
  for (size_t j = 0; j < k; ++j)
    for (int i = 0; i < n_; ++i) corr_[i] = corr_[i] + dl[j] * Xn_[j][i];
}

// Each load within [0, hi] to the force scale's tolerance (SurfaceHold.check_loads).
bool Newton::loads_ok() {
  double scale = 0.0;       // the largest of the residual's terms (the scheme's, weighed)
  for (const double *x : terms_)
    for (int i = 0; i < n_; ++i) scale = std::max(scale, std::fabs(x[i]));
  for (double h : hi_) scale = std::max(scale, h);
  const double tol = sp_->rtol * scale;
  for (size_t j = 0; j < surf_.size(); ++j) {
    if (lam_[j] < -tol || lam_[j] > hi_[j] + tol) {
      why_load = lam_[j];
      why_hi = hi_[j];
      return false;
    }
  }
  return true;
}

// The step ended on the surface: its own work from s0 with the held loads (the iterate's
// own f_n and C v, whatever the scheme's balance), then the state past the surface, the
// jumping forces on, with its consistent acceleration (newton.py _switch and
// NewmarkStepper.end_state).
void Newton::restart(const State &s0, State &s1) {
  Vec &g = abs1_, &dq = abs2_;
  for (int i = 0; i < n_; ++i) {
    g[i] = 0.5 * ((s0.fn[i] - s0.Cv[i]) + (fn_[i] - Cv_[i]));
    dq[i] = q1_[i] - s0.q[i];
  }
  switch_work = dot(g.data(), dq.data());
  m_->forces_held(s1.t, q1_.data(), v1_.data(), fc_on_.data(), fn_on_.data(), bits_on_.data(),
                  mode_on_.data());
  consistent_acceleration(fc_on_.data(), fn_on_.data(), Cv_.data(), Kq_.data(), a_on_.data());
  s1.a = a_on_;
  s1.fn = fn_on_;
  s1.fc = fc_on_;
  s1.bits = bits_on_;
  switched = true;
}

// a = M^-1 (f_c + f_n - C v - K q) on the rows with mass, 0 on the others (NewtonCore.
// consistent_acceleration: after a hold, C v1 and K q1 of the last residual).
void Newton::consistent_acceleration(const double *fc, const double *fn, const double *Cv,
                                     const double *Kq, double *a) {
  const Model &m = *m_;
  if (!m_lu_built_) {
    massive_.clear();
    for (int i = 0; i < n_; ++i)
      if (m.M.ptr[i + 1] > m.M.ptr[i]) massive_.push_back(i);
    const int nm = (int)massive_.size();
    std::vector<int> where(n_, -1);
    for (int ii = 0; ii < nm; ++ii) where[massive_[ii]] = ii;
    m_lu_.assign((size_t)nm * nm, 0.0);
    for (int ii = 0; ii < nm; ++ii) {
      const int i = massive_[ii];
      for (int32_t p = m.M.ptr[i]; p < m.M.ptr[i + 1]; ++p) {
        const int jj = where[m.M.col[p]];
        if (jj >= 0) m_lu_[(size_t)jj * nm + ii] = sp_->m_val[p];    // column-major
      }
    }
    m_piv_.assign(std::max(nm, 1), 0);
    int info = 0;
    if (nm > 0) dgetrf_(&nm, &nm, m_lu_.data(), &nm, m_piv_.data(), &info);
    m_lu_built_ = true;
  }
  const int nm = (int)massive_.size();
  std::fill(a, a + n_, 0.0);
  if (nm == 0) return;
  for (int ii = 0; ii < nm; ++ii) {
    const int i = massive_[ii];
    rhs_[ii] = fc[i] + fn[i] - Cv[i] - Kq[i];
  }
  int info = 0, one = 1;
  dgetrs_("N", &nm, &one, m_lu_.data(), &nm, m_piv_.data(), rhs_.data(), &nm, &info, 1);
  for (int ii = 0; ii < nm; ++ii) a[massive_[ii]] = rhs_[ii];
}

// q1, v1, a1 of the iterate; its round-off sizes are made when the test needs them.
void Newton::iterate(const Scheme &scheme, const State &s0, double dt) {
  scheme.kinematics(s0, dt, delta_.data(), q1_.data(), v1_.data(), a1_.data());
  sizes_made_ = false;
}

// The unbalanced force r of the iterate, and per DOF group its largest entry, the largest
// force term, and (after a correction) the largest correction and increment. False when r
// is not finite.
bool Newton::residual(double t1, bool have_corr) {
  const gk_spec &sp = *sp_;
  const int n = n_;
  if (!hold_ && held_) {   // the held law of newmark-events' sub-steps (evaluate_in)
    m_->forces_held(t1, q1_.data(), v1_.data(), fc_.data(), fn_.data(), bits_.data(), held_);
  } else if (!hold_) {
    m_->forces(t1, q1_.data(), v1_.data(), fc_.data(), fn_.data(), bits_.data());
  } else {          // SurfaceHold.forces: the held regime, plus the loads on its surfaces
    m_->forces_held(t1, q1_.data(), v1_.data(), fc_.data(), fn_.data(), bits_.data(),
                    mode_held_.data());
    surface_rows(q1_.data(), v1_.data());
    for (size_t j = 0; j < surf_.size(); ++j)
      for (int i = 0; i < n; ++i) fn_[i] = fn_[i] + lam_[j] * N_[j][i];
  }
  m_->linear_terms(a1_.data(), v1_.data(), q1_.data(), Ma_.data(), Cv_.data(), Kq_.data());
  if (balance_) {   // w x1 + x0 per term (GeneralizedAlphaStepper.equations' terms)
    const double *own[5] = {fc_.data(), fn_.data(), Ma_.data(), Cv_.data(), Kq_.data()};
    for (int k = 0; k < 5; ++k) {
      const double w = balance_->w[k], *x = own[k], *x0 = balance_->old[k].data();
      double *t = tw_[k].data();
      for (int i = 0; i < n; ++i) t[i] = w * x[i] + x0[i];
    }
  }
  const double *tc = terms_[0], *tn = terms_[1], *tM = terms_[2], *tC = terms_[3],
               *tK = terms_[4];
  bool finite = true;
  for (int gi = 0; gi < m_->n_groups; ++gi) {
    g_res_[gi] = 0.0; g_scale_[gi] = 0.0; g_corr_[gi] = 0.0; g_delta_[gi] = 0.0;
  }
  for (int i = 0; i < n; ++i) {
    const double Ma = tM[i], Cv = tC[i], Kq = tK[i];
    double ri = tc[i] + tn[i] - Ma - Cv - Kq;
    if (!std::isfinite(ri)) finite = false;
    if (rows_ && !rows_[i]) ri = 0.0;  // a held row is not this solve's (NewtonCore: r[held] = 0)
    r_[i] = ri;
    double sc = std::max(std::max(std::max(std::fabs(tc[i]), std::fabs(tn[i])),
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

// The relative test per DOF group (NewtonCore.converged). A residual entry at or below its
// round-off level counts as zero; that level is computed only for the entries that could
// decide the test (above 1e-3 of the tolerance), which gives the same answer as flooring
// every entry first. A pass raises the groups' floors to their force levels, as the
// Python core's does, even when the iterate then fails the hold's surface or load test.
bool Newton::converged(bool have_corr) {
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
  for (int gi = 0; gi < m_->n_groups; ++gi)
    floors_[gi] = std::max(floors_[gi], 1e-6 * g_scale_[gi]);
  return true;
}

// The converged iterate as s1.
void Newton::accept(double t1, State &s1) {
  s1.t = t1;
  s1.q = q1_;
  s1.v = v1_;
  s1.a = a1_;
  s1.fn = fn_;
  s1.fc = fc_;
  s1.Cv = Cv_;
  s1.Kq = Kq_;
  s1.bits = bits_;
}

// The scheme's round-off sizes of the iterate, and in the exact mode the round-off level
// of every entry, 64 eps (|M| @ acc + |C| @ vel + |K| @ pos), as numpy evaluates it
// (NewtonCore.roundoff_sizes).
void Newton::roundoff_sizes() {
  scheme_->sizes(*s0_, dt_, delta_.data(), v1_.data(), Sizes{acc_.data(), vel_.data(),
                                                             pos_.data()});
  if (m_->exact) {
    const gk_spec &sp = *sp_;
    blas_mv(n_, sp.dense_am, acc_.data(), ro_.data());
    blas_mv(n_, sp.dense_ac, vel_.data(), tmp_.data());
    blas_mv(n_, sp.dense_ak, pos_.data(), tmp2_.data());
    for (int i = 0; i < n_; ++i) ro_[i] = 64 * EPS * (ro_[i] + tmp_[i] + tmp2_[i]);
  }
  sizes_made_ = true;
}

// Round-off level of residual entry i: 64 eps times the size of the terms before they
// cancel, |M| acc + |C| vel + |K| pos with the whole matrices' entries, formed here row by
// row from the scheme's sizes.
double Newton::roundoff(int i) {
  if (!sizes_made_) roundoff_sizes();
  if (m_->exact) return ro_[i];
  const Model &m = *m_;
  double rM = 0.0, rC = 0.0, rK = 0.0;
  for (int32_t p = m.M.ptr[i]; p < m.M.ptr[i + 1]; ++p) rM += m.absM[p] * acc_[m.M.col[p]];
  for (int32_t p = m.CK.ptr[i]; p < m.CK.ptr[i + 1]; ++p) {
    const int32_t j = m.CK.col[p];
    rC += m.absC[p] * vel_[j];
    rK += m.absK[p] * pos_[j];
  }
  return 64 * EPS * (rM + rC + rK);
}

// Whether an entry of group gi above ``level`` stays above its round-off level.
bool Newton::above_roundoff(int gi, double level) {
  for (int32_t i : m_->group_rows[gi]) {
    const double ar = std::fabs(r_[i]);
    if (ar > level && ar > roundoff(i)) return true;
  }
  return false;
}

// ------------------------------------------------------------------------- halving
Stepper::Stepper() = default;
Stepper::~Stepper() = default;

const EventStats *Stepper::event_stats() const { return events_ ? &events_->stats : nullptr; }

void Stepper::build(Model &model, LinearSolver &solver, const gk_spec &sp) {
  m_ = &model;
  scheme_ = sp.scheme;
  switch (scheme_) {
    case GK_SCHEME_NEWMARK: newmark_ = Newmark(sp.beta, sp.gamma); break;
    case GK_SCHEME_GENERALIZED_ALPHA:
      if (!(sp.rho_inf >= 0.0 && sp.rho_inf <= 1.0)) throw Refusal("rho_inf outside [0, 1]");
      alpha_ = GeneralizedAlpha(sp.rho_inf);
      break;
    case GK_SCHEME_BATHE: newmark_ = Newmark(0.25, 0.5); break;   // BatheStepper's
    case GK_SCHEME_NEWMARK_EVENTS: newmark_ = Newmark(sp.beta, sp.gamma); break;
    default: throw Refusal("unknown scheme " + std::to_string(scheme_));
  }
  newton_.build(model, solver, sp);
  events_.reset();
  partitioned_.reset();
  if (sp.coupling != GK_COUPLING_NONE) {
    // PartitionedStepper: Newmark (its beta, gamma) whatever the scene's scheme
    if (scheme_ != GK_SCHEME_NEWMARK) throw Refusal("a partitioned coupling runs newmark");
    partitioned_ = std::make_unique<Partitioned>();
    partitioned_->build(model, newton_, newmark_, sp, solver.rotor_rows());
  }
  if (scheme_ == GK_SCHEME_NEWMARK_EVENTS) {
    events_ = std::make_unique<EventNewmark>();
    events_->build(model, newton_, newmark_, sp);
  }
  pool_.resize(sp.max_halvings + 2);
  for (State &s : pool_) s.resize(model.n);
  half_.resize(model.n);
}

int Stepper::step(const State &s, double dt, State &out, int &iters) {
  sub_ = GK_SUBSTEP_STEP;
  if (partitioned_) {
    const int r = partitioned_->step(s, dt, out, iters);
    sub_ = partitioned_->sub;
    return r;
  }
  if (scheme_ == GK_SCHEME_NEWMARK) return newton_.solve(newmark_, s, dt, out, iters);
  if (scheme_ == GK_SCHEME_NEWMARK_EVENTS) {
    const int r = events_->step(s, dt, out, iters);
    sub_ = events_->sub;
    return r;
  }
  if (scheme_ == GK_SCHEME_GENERALIZED_ALPHA) {
    alpha_.pose(*m_, s);
    return newton_.solve(alpha_, s, dt, out, iters);
  }
  // Bathe: the trapezoidal rule over the first half (restarting past a surface there),
  // then three-point backward Euler from (s, the half step) to s.t + dt. A switch at the
  // end books the work from s (BatheStepper.step: its end_state(s0, ...)).
  int half_iters = 0, bdf_iters = 0;
  sub_ = GK_SUBSTEP_TRAPEZOIDAL;
  int r = newton_.solve(newmark_, s, 0.5 * dt, half_, half_iters);
  if (r != Newton::CONVERGED) return r;
  sub_ = GK_SUBSTEP_BACKWARD_EULER;
  bdf_.half = &half_;
  r = newton_.solve(bdf_, s, dt, out, bdf_iters);
  if (r != Newton::CONVERGED) return r;
  iters = half_iters + bdf_iters;
  return r;
}

bool Stepper::advance(const State &s, double dt, int halvings_left, int depth, State &out,
                      int64_t &iterations, int64_t &halvings) {
  if (depth == 0) {
    booked = false;
    work = 0.0;
  }
  int its = 0;
  if (step(s, dt, out, its) == Newton::CONVERGED) {
    iterations += its;
    // this piece's work, booked by the step or by the trapezoidal rule (base.py _booked_work;
    // newmark-events books every piece: its step_work is never None)
    if (events_) {
      booked = true;
      work += events_->step_work;
    } else if (newton_.switched && !partitioned_) {   // (the exchange restarts nothing)
      booked = true;
      work += newton_.switch_work;
    } else {
      work += trapezoid_work(*m_, s, out, scratch_g_, scratch_dq_);
    }
    return true;
  }
  if (halvings_left == 0) {
    failure.t = s.t;
    failure.dt = dt;
    failure.depth = depth;
    failure.why_kind = newton_.why_kind;
    failure.why_t1 = newton_.why_t1;
    failure.why_dt = newton_.why_dt;
    failure.why_load = newton_.why_load;
    failure.why_hi = newton_.why_hi;
    failure.sub = sub_;
    if (partitioned_ && partitioned_->failed_interface) {
      failure.why_kind = Newton::INTERFACE;
      failure.why_t1 = s.t + dt;
      failure.why_dt = dt;
      failure.exchanges = partitioned_->exchanges;
      failure.first = partitioned_->first;
      failure.last = partitioned_->last;
    }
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

double trapezoid_work(const Model &m, const State &s0, const State &s1, Vec &g, Vec &dq) {
  const int n = m.n;
  double dW = 0.0;
  if (m.exact) {
    g.resize(n);
    dq.resize(n);
    for (int i = 0; i < n; ++i) {
      double g0 = s0.fn[i] - s0.Cv[i], g1 = s1.fn[i] - s1.Cv[i];
      g[i] = 0.5 * (g0 + g1);
      dq[i] = s1.q[i] - s0.q[i];
    }
    dW = blas_dot(n, g.data(), dq.data());
  } else {
    for (int i = 0; i < n; ++i) {
      double g0 = s0.fn[i] - s0.Cv[i], g1 = s1.fn[i] - s1.Cv[i];
      dW += 0.5 * (g0 + g1) * (s1.q[i] - s0.q[i]);
    }
  }
  return dW;
}

double EnergyAudit::update(const State &s0, const State &s1, const double *work) {
  double dW = work ? *work : trapezoid_work(*m_, s0, s1, g_, dq_);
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
