// GEARS kernel: the factorizations of K_eff (solver.h): dense LU, or Woodbury on the
// envelope LU of the base.

#include "solver.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "model.h"

namespace gk {

void LinearSolver::build(const Model &model, const gk_spec &sp) {
  model_ = &model;
  sp_ = &sp;
  n_ = model.n;
  rotor_row_.assign(n_, 1);
  if (sp.coupling != GK_COUPLING_NONE)
    for (int32_t j = 0; j < sp.n_housing_dofs; ++j) rotor_row_[sp.housing_dofs[j]] = 0;
  rotor_idx_.clear();
  for (int i = 0; i < n_; ++i)
    if (rotor_row_[i]) rotor_idx_.push_back(i);
  gather_.assign(n_, 0.0);
  use_woodbury_ = sp.solver == 1 && !sp.exact;
  if (use_woodbury_) {
    B_.n = n_; B_.ptr = sp.b_ptr; B_.col = sp.b_col;
    base_pattern_.pattern(n_, sp.b_ptr, sp.b_col);
  }
}

// The key within a tag's cache: dt and the discrete state.
std::string LinearSolver::key_of(double dt, const std::vector<uint8_t> &bits) {
  std::string key(sizeof(double) + bits.size(), '\0');
  std::memcpy(&key[0], &dt, sizeof(double));
  if (!bits.empty()) std::memcpy(&key[sizeof(double)], bits.data(), bits.size());
  return key;
}

void LinearSolver::drop(FactorTag tag, double dt, const std::vector<uint8_t> &bits) {
  Cache &cache = caches_[tag];
  auto it = cache.factors.find(key_of(dt, bits));
  if (it == cache.factors.end()) return;
  if (last_factor_ == it->second.get()) last_factor_ = nullptr;
  cache.factors.erase(it);
  for (auto c = cache.contexts.begin(); c != cache.contexts.end(); ++c) {
    if ((*c)->dt != dt) continue;
    for (const auto &kv : cache.factors)
      if (kv.second->ctx == c->get()) return;      // another state of this dt uses it
    cache.contexts.erase(c);
    return;
  }
}

const Factor &LinearSolver::factor(FactorTag tag, double dt, const Coefficients &co,
                                   const std::vector<uint8_t> &bits) {
  const std::string key = key_of(dt, bits);
  if (last_factor_ && tag == last_tag_ && key == last_key_) return *last_factor_;
  Cache &cache = caches_[tag];
  auto it = cache.factors.find(key);
  if (it == cache.factors.end()) {
    if ((int32_t)cache.factors.size() > sp_->cache_limit) {
      cache.factors.clear();
      cache.contexts.clear();
    }
    auto f = std::make_unique<Factor>();
    f->restricted = tag == TAG_ROTOR && (int)rotor_idx_.size() < n_;
    bool done = false;
    if (use_woodbury_) {
      done = woodbury_factor(*f, cache, dt, co, bits);
      if (!done) ++dense_fallbacks;
    }
    if (!done) dense_factor(*f, co, bits);
    ++factorizations;
    it = cache.factors.emplace(key, std::move(f)).first;
  }
  last_tag_ = tag;
  last_key_ = key;
  last_factor_ = it->second.get();
  return *last_factor_;
}

void LinearSolver::dense_factor(Factor &f, const Coefficients &co,
                                const std::vector<uint8_t> &bits) {
  const gk_spec &sp = *sp_;
  const Model &m = *model_;
  const int n = n_;
  const double cK = co.cK, cC = co.cC, cM = co.cM;
  f.dense = true;
  f.lu.assign((size_t)n * n, 0.0);
  double *A = f.lu.data();   // column-major: A[i + j n]
  for (int i = 0; i < n; ++i)
    for (int32_t p = m.CK.ptr[i]; p < m.CK.ptr[i + 1]; ++p)
      A[i + (size_t)m.CK.col[p] * n] = cK * sp.k_val[p] + cC * sp.c_val[p];
  for (int i = 0; i < n; ++i)
    for (int32_t p = m.M.ptr[i]; p < m.M.ptr[i + 1]; ++p)
      A[i + (size_t)m.M.col[p] * n] += cM * sp.m_val[p];
  std::vector<int32_t> act;
  m.active_slots(bits.data(), act);
  for (int32_t j : act) {
    const Slot &s = m.slots[j];
    double a = cK * s.k + cC * s.c;
    for (int32_t p = 0; p < s.u.n; ++p)
      for (int32_t q = 0; q < s.w.n; ++q)
        A[s.u.idx[p] + (size_t)s.w.idx[q] * n] += a * (s.u.val[p] * s.w.val[q]);
  }
  int nn = n;
  if (f.restricted) {    // K_eff[R, R]: numpy's K_eff[np.ix_(R, R)], column-major
    nn = (int)rotor_idx_.size();
    Vec sub((size_t)nn * nn);
    for (int jj = 0; jj < nn; ++jj) {
      const size_t col = (size_t)rotor_idx_[jj] * n;
      for (int ii = 0; ii < nn; ++ii) sub[ii + (size_t)jj * nn] = A[rotor_idx_[ii] + col];
    }
    f.lu.swap(sub);
    A = f.lu.data();
  }
  f.ipiv.assign(nn, 0);
  int info = 0;
  dgetrf_(&nn, &nn, A, &nn, f.ipiv.data(), &info);
  // A singular K_eff (info > 0) still gives factors, as scipy's lu_factor does (it only
  // warns); the solve then yields non-finite corrections and the step fails.
}

// The base of dt, and A^-1 u_j of each candidate term; for a factor of K_eff[R, R]
// (restricted) with u_j's entries on R only, so that Woodbury adds u_R w_R^T (the solve's
// x has no entries off R: w . x is w_R . x_R).
DtContext *LinearSolver::context(Cache &cache, double dt, const Coefficients &co,
                                 bool restricted) {
  for (auto &c : cache.contexts)
    if (c->dt == dt) return c.get();
  const gk_spec &sp = *sp_;
  const std::vector<Slot> &slots = model_->slots;
  const int n = n_;
  auto c = std::make_unique<DtContext>();
  c->dt = dt;
  c->co = co;
  c->env = base_pattern_;
  c->perm = sp.b_perm;
  c->work.assign(n, 0.0);
  c->ok = c->env.factor(B_.ptr, B_.col, sp.bk_val, sp.bc_val, sp.bm_val, co.cK, co.cC, co.cM);
  if (c->ok) {
    size_t r = slots.size();
    c->Z.assign(r, Vec(n, 0.0));
    for (size_t j = 0; j < r; ++j) {
      const Row &u = slots[j].u;
      for (int32_t p = 0; p < u.n; ++p)
        if (!restricted || rotor_row_[u.idx[p]]) c->Z[j][u.idx[p]] += u.val[p];
      c->solve(c->Z[j].data());
    }
    c->G.assign(r * r, 0.0);
    for (size_t i = 0; i < r; ++i)
      for (size_t j = 0; j < r; ++j) c->G[i * r + j] = slots[i].w.dot(c->Z[j].data());
  }
  cache.contexts.push_back(std::move(c));
  return cache.contexts.back().get();
}

bool LinearSolver::woodbury_factor(Factor &f, Cache &cache, double dt, const Coefficients &co,
                                   const std::vector<uint8_t> &bits) {
  DtContext *c = context(cache, dt, co, f.restricted);
  if (!c->ok) return false;
  const std::vector<Slot> &slots = model_->slots;
  const int n = n_;
  const double cK = c->co.cK, cC = c->co.cC;
  f.dense = false;
  f.ctx = c;
  std::vector<int32_t> act;
  model_->active_slots(bits.data(), act);
  f.cols.clear();
  for (int32_t j = 0; j < model_->n_perm; ++j)
    if (cK * slots[j].k + cC * slots[j].c != 0.0) f.cols.push_back(j);
  for (int32_t j : act)
    if (cK * slots[j].k + cC * slots[j].c != 0.0) f.cols.push_back(j);
  const int m = (int)f.cols.size();
  const size_t r = slots.size();
  Vec cap((size_t)m * m, 0.0);
  for (int a = 0; a < m; ++a) {
    for (int b = 0; b < m; ++b) cap[a * m + b] = c->G[f.cols[a] * r + f.cols[b]];
    const Slot &s = slots[f.cols[a]];
    cap[a * m + a] += 1.0 / (cK * s.k + cC * s.c);
  }
  if (m > 0 && !f.cap.factor(m, cap)) return false;
  f.cap.m = m;
  // Q = Z_J Cap^-1, so that a solve is x = y - Q (W_J^T y) with y = A^-1 b
  f.Q.assign(m, Vec(n, 0.0));
  Vec e(m);
  for (int b = 0; b < m; ++b) {
    std::fill(e.begin(), e.end(), 0.0);
    e[b] = 1.0;
    f.cap.solve(e.data());                  // e = Cap^-1 e_b, column b of Cap^-1
    for (int a = 0; a < m; ++a) {           // Q[:, b] += Z_a Cap^-1[a, b]
      const double w = e[a];
      if (w == 0.0) continue;
      const double *z = c->Z[f.cols[a]].data();
      double *qb = f.Q[b].data();
      for (int i = 0; i < n; ++i) qb[i] += z[i] * w;
    }
  }
  return verify(f, co, bits);
}

// Check a factorization on a test vector: |K_eff x - b| <= 1e-11 |K_eff| |x| row-wise.
bool LinearSolver::verify(const Factor &f, const Coefficients &co,
                          const std::vector<uint8_t> &bits) const {
  const gk_spec &sp = *sp_;
  const Model &m = *model_;
  const int n = n_;
  const double cK = co.cK, cC = co.cC, cM = co.cM;
  // K_eff[R, R] (restricted): the test vector on R, its solution must have nothing off R
  const std::vector<uint8_t> all(n, 1);
  const std::vector<uint8_t> &on = f.restricted ? rotor_row_ : all;
  Vec b(n, 0.0), x(n), y(n, 0.0), ya(n, 0.0);
  for (int i = 0; i < n; ++i)
    if (on[i]) b[i] = std::sin(1.0 + 0.7 * i) + 0.1;
  x = b;
  solve_rows(f, x.data());
  for (int i = 0; i < n; ++i)
    if (!on[i] && x[i] != 0.0) return false;     // the base couples R to the other rows
  for (int i = 0; i < n; ++i) {
    for (int32_t p = m.CK.ptr[i]; p < m.CK.ptr[i + 1]; ++p) {
      double a = cK * sp.k_val[p] + cC * sp.c_val[p];
      y[i] += a * x[m.CK.col[p]];
      ya[i] += std::fabs(a * x[m.CK.col[p]]);
    }
    for (int32_t p = m.M.ptr[i]; p < m.M.ptr[i + 1]; ++p) {
      y[i] += cM * sp.m_val[p] * x[m.M.col[p]];
      ya[i] += std::fabs(cM * sp.m_val[p] * x[m.M.col[p]]);
    }
  }
  std::vector<int32_t> act;
  m.active_slots(bits.data(), act);
  for (int32_t j : act) {
    const Slot &s = m.slots[j];
    double a = (cK * s.k + cC * s.c) * s.w.dot(x.data());
    for (int32_t p = 0; p < s.u.n; ++p) {
      y[s.u.idx[p]] += a * s.u.val[p];
      ya[s.u.idx[p]] += std::fabs(a * s.u.val[p]);
    }
  }
  double worst = 0.0, big = 0.0;
  for (int i = 0; i < n; ++i) {
    if (!on[i]) continue;
    if (!std::isfinite(y[i])) return false;
    worst = std::max(worst, std::fabs(y[i] - b[i]));
    big = std::max(big, ya[i]);
  }
  return worst <= 1e-11 * big;
}

void LinearSolver::solve(const Factor &f, double *x) const {
  if (f.restricted)
    for (int i = 0; i < n_; ++i)
      if (!rotor_row_[i]) x[i] = 0.0;
  solve_rows(f, x);
}

// x = K_eff^-1 x, or x[R] = K_eff[R, R]^-1 x[R] with x zero off R already.
void LinearSolver::solve_rows(const Factor &f, double *x) const {
  const int n = n_;
  if (f.dense) {
    int info = 0, one = 1;
    if (!f.restricted) {
      int nn = n;
      dgetrs_("N", &nn, &one, f.lu.data(), &nn, f.ipiv.data(), x, &nn, &info, 1);
      return;
    }
    int nn = (int)rotor_idx_.size();       // numpy's lu_solve(lu, rhs[R]) into out[R]
    for (int ii = 0; ii < nn; ++ii) gather_[ii] = x[rotor_idx_[ii]];
    dgetrs_("N", &nn, &one, f.lu.data(), &nn, f.ipiv.data(), gather_.data(), &nn, &info, 1);
    for (int ii = 0; ii < nn; ++ii) x[rotor_idx_[ii]] = gather_[ii];
    return;
  }
  const DtContext *c = f.ctx;
  c->solve(x);
  const int m = f.cap.m;
  if (m == 0) return;
  double g[256];
  std::vector<double> gbig;
  double *gp = g;
  if (m > 256) { gbig.resize(m); gp = gbig.data(); }
  const std::vector<Slot> &slots = model_->slots;
  for (int a = 0; a < m; ++a) gp[a] = slots[f.cols[a]].w.dot(x);
  for (int b = 0; b < m; ++b) {
    const double *qb = f.Q[b].data();
    const double tb = gp[b];
    for (int i = 0; i < n; ++i) x[i] -= qb[i] * tb;
  }
}

}  // namespace gk
