// GEARS kernel: the factorizations of K_eff (dense LU, Woodbury on the envelope LU) and the linear terms (see run.h).

#include "run.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace gk {

// ---------------------------------------------------------------------- factors
std::string Run::make_key(double dt) const {
  std::string key(sizeof(double) + bits.size(), '\0');
  std::memcpy(&key[0], &dt, sizeof(double));
  if (!bits.empty()) std::memcpy(&key[sizeof(double)], bits.data(), bits.size());
  return key;
}

// The active tangent slots of the current state, in the Python tangent order.
void Run::active_slots(std::vector<int32_t> &out) const {
  out.clear();
  for (const Element &e : nl) {
    if (e.kind == GK_BILINEAR && bits[e.state_off]) out.push_back(e.slot[0]);
    if (e.kind == GK_GEAR)
      for (int i = 0; i < 2; ++i)
        if (bits[e.state_off + i]) out.push_back(e.slot[i]);
  }
}

void Run::dense_factor(Factor &f, double dt) {
  const double cC = sp.gamma / (sp.beta * dt);
  const double cM = 1.0 / (sp.beta * dt * dt);
  f.dense = true;
  f.lu.assign((size_t)n * n, 0.0);
  double *A = f.lu.data();   // column-major: A[i + j n]
  for (int i = 0; i < n; ++i)
    for (int32_t p = CK.ptr[i]; p < CK.ptr[i + 1]; ++p)
      A[i + (size_t)CK.col[p] * n] = sp.k_val[p] + cC * sp.c_val[p];
  for (int i = 0; i < n; ++i)
    for (int32_t p = M.ptr[i]; p < M.ptr[i + 1]; ++p)
      A[i + (size_t)M.col[p] * n] += cM * sp.m_val[p];
  std::vector<int32_t> act;
  active_slots(act);
  for (int32_t j : act) {
    const Slot &s = slots[j];
    double a = s.k + cC * s.c;
    for (int32_t p = 0; p < s.u.n; ++p)
      for (int32_t q = 0; q < s.w.n; ++q)
        A[s.u.idx[p] + (size_t)s.w.idx[q] * n] += a * (s.u.val[p] * s.w.val[q]);
  }
  f.ipiv.assign(n, 0);
  int info = 0, nn = n;
  dgetrf_(&nn, &nn, A, &nn, f.ipiv.data(), &info);
  // A singular K_eff (info > 0) still gives factors, as scipy's lu_factor does (it only
  // warns); the solve then yields non-finite corrections and the step fails.
}

DtContext *Run::context(double dt) {
  for (auto &c : contexts)
    if (c->dt == dt) return c.get();
  auto c = std::make_unique<DtContext>();
  c->dt = dt;
  c->cC = sp.gamma / (sp.beta * dt);
  c->cM = 1.0 / (sp.beta * dt * dt);
  c->env = base_pattern;
  c->perm = sp.b_perm;
  c->work.assign(n, 0.0);
  c->ok = c->env.factor(B.ptr, B.col, sp.bk_val, sp.bc_val, sp.bm_val, c->cC, c->cM);
  if (c->ok) {
    size_t r = slots.size();
    c->Z.assign(r, Vec(n, 0.0));
    for (size_t j = 0; j < r; ++j) {
      const Row &u = slots[j].u;
      for (int32_t p = 0; p < u.n; ++p) c->Z[j][u.idx[p]] += u.val[p];
      c->solve(c->Z[j].data());
    }
    c->G.assign(r * r, 0.0);
    for (size_t i = 0; i < r; ++i)
      for (size_t j = 0; j < r; ++j) c->G[i * r + j] = slots[i].w.dot(c->Z[j].data());
  }
  contexts.push_back(std::move(c));
  return contexts.back().get();
}

bool Run::woodbury_factor(Factor &f, double dt) {
  DtContext *c = context(dt);
  if (!c->ok) return false;
  f.dense = false;
  f.ctx = c;
  std::vector<int32_t> act;
  active_slots(act);
  f.cols.clear();
  for (int32_t j = 0; j < n_perm; ++j)
    if (slots[j].k + c->cC * slots[j].c != 0.0) f.cols.push_back(j);
  for (int32_t j : act)
    if (slots[j].k + c->cC * slots[j].c != 0.0) f.cols.push_back(j);
  const int m = (int)f.cols.size();
  const size_t r = slots.size();
  Vec cap((size_t)m * m, 0.0);
  for (int a = 0; a < m; ++a) {
    for (int b = 0; b < m; ++b) cap[a * m + b] = c->G[f.cols[a] * r + f.cols[b]];
    const Slot &s = slots[f.cols[a]];
    cap[a * m + a] += 1.0 / (s.k + c->cC * s.c);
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
  return verify(f, dt);
}

// Check a factorization on a test vector: |K_eff x - b| <= 1e-11 |K_eff| |x| row-wise.
bool Run::verify(Factor &f, double dt) {
  const double cC = sp.gamma / (sp.beta * dt);
  const double cM = 1.0 / (sp.beta * dt * dt);
  Vec b(n), x(n), y(n, 0.0), ya(n, 0.0);
  for (int i = 0; i < n; ++i) b[i] = std::sin(1.0 + 0.7 * i) + 0.1;
  x = b;
  solve(f, x.data());
  for (int i = 0; i < n; ++i) {
    for (int32_t p = CK.ptr[i]; p < CK.ptr[i + 1]; ++p) {
      double a = sp.k_val[p] + cC * sp.c_val[p];
      y[i] += a * x[CK.col[p]];
      ya[i] += std::fabs(a * x[CK.col[p]]);
    }
    for (int32_t p = M.ptr[i]; p < M.ptr[i + 1]; ++p) {
      y[i] += cM * sp.m_val[p] * x[M.col[p]];
      ya[i] += std::fabs(cM * sp.m_val[p] * x[M.col[p]]);
    }
  }
  std::vector<int32_t> act;
  active_slots(act);
  for (int32_t j : act) {
    const Slot &s = slots[j];
    double a = (s.k + cC * s.c) * s.w.dot(x.data());
    for (int32_t p = 0; p < s.u.n; ++p) {
      y[s.u.idx[p]] += a * s.u.val[p];
      ya[s.u.idx[p]] += std::fabs(a * s.u.val[p]);
    }
  }
  double worst = 0.0, big = 0.0;
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(y[i])) return false;
    worst = std::max(worst, std::fabs(y[i] - b[i]));
    big = std::max(big, ya[i]);
  }
  return worst <= 1e-11 * big;
}

Factor *Run::factor(double dt) {
  std::string key = make_key(dt);
  if (last_factor && key == last_key) return last_factor;
  auto it = factors.find(key);
  if (it == factors.end()) {
    if ((int32_t)factors.size() > sp.cache_limit) {
      factors.clear();
      contexts.clear();
    }
    auto f = std::make_unique<Factor>();
    bool done = false;
    if (use_woodbury) {
      done = woodbury_factor(*f, dt);
      if (!done) ++dense_fallbacks;
    }
    if (!done) dense_factor(*f, dt);
    ++factorizations;
    it = factors.emplace(key, std::move(f)).first;
  }
  last_key = key;
  last_factor = it->second.get();
  return last_factor;
}

void Run::solve(const Factor &f, double *x) {
  if (f.dense) {
    int info = 0, nn = n, one = 1;
    dgetrs_("N", &nn, &one, f.lu.data(), &nn, f.ipiv.data(), x, &nn, &info, 1);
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
  for (int a = 0; a < m; ++a) gp[a] = slots[f.cols[a]].w.dot(x);
  for (int b = 0; b < m; ++b) {
    const double *qb = f.Q[b].data();
    const double tb = gp[b];
    for (int i = 0; i < n; ++i) x[i] -= qb[i] * tb;
  }
}

// M a, C v, K q: M on its own pattern; C, K on the residual pattern, which is either the
// whole matrices or (solver 1) the base without the housed bearings, whose rank-one
// terms are added after (the housing's block is dense only through them).
void Run::linear_terms(const double *a, const double *v, const double *q, double *Ma, double *Cv,
                       double *Kq) {
  if (sp.exact) {
    blas_mv(n, sp.dense_m, a, Ma);
    blas_mv(n, sp.dense_c, v, Cv);
    blas_mv(n, sp.dense_k, q, Kq);
    return;
  }
  MCK.mul(a, v, q, Ma, Cv, Kq);
  for (int32_t j = 0; j < n_perm; ++j) {
    const Slot &t = slots[j];
    t.u.axpy2(t.k * t.w.dot(q), Kq, t.c * t.w.dot(v), Cv);
  }
}

}  // namespace gk
