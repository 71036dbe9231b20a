// GEARS kernel: linear algebra (linalg.h): the spec's rows, the union of an element's
// rows, M, C, K in one CSR pass, the envelope LU, the small LU.

#include "linalg.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <string>
#include <utility>

namespace gk {

void RowTable::init(const gk_spec &sp) {
  sp_ = &sp;
  runs_.assign(sp.n_rows, {});
}

Row RowTable::row(int32_t r) {
  const gk_spec &sp = *sp_;
  if (r < 0 || r >= sp.n_rows)
    throw Refusal("a row index outside the rows: " + std::to_string(r));
  Row x;
  x.idx = sp.row_idx + sp.row_ptr[r];
  x.val = sp.row_val + sp.row_ptr[r];
  x.n = sp.row_ptr[r + 1] - sp.row_ptr[r];
  std::vector<int32_t> &runs = runs_[r];
  if (runs.empty()) {
    for (int32_t k = 0; k < x.n;) {
      int32_t e = k + 1;
      while (e < x.n && x.idx[e] == x.idx[e - 1] + 1) ++e;
      if (e - k >= 8) { runs.push_back(k); runs.push_back(e); }
      k = e;
    }
    if (runs.empty()) runs.push_back(-1);   // computed: none
  }
  if (runs[0] >= 0) {
    x.runs = runs.data();
    x.n_runs = (int32_t)runs.size() / 2;
  }
  if (sp.exact) {
    x.dense = sp.dense_rows + (size_t)r * sp.n;
    x.n_dense = sp.n;
  }
  return x;
}

void Union::build(const std::vector<Row> &rows) {
  std::vector<int32_t> all;
  for (const Row &r : rows)
    for (int32_t k = 0; k < r.n; ++k) all.push_back(r.idx[k]);
  std::sort(all.begin(), all.end());
  all.erase(std::unique(all.begin(), all.end()), all.end());
  idx = all;
  cols.assign(rows.size(), Vec(idx.size(), 0.0));
  for (size_t j = 0; j < rows.size(); ++j)
    for (int32_t k = 0; k < rows[j].n; ++k) {
      size_t p = std::lower_bound(idx.begin(), idx.end(), rows[j].idx[k]) - idx.begin();
      cols[j][p] += rows[j].val[k];
    }
}

void Csr3::build(int n_, const int32_t *mp, const int32_t *mc, const double *mv,
                 const int32_t *rp, const int32_t *rc, const double *cv, const double *kv) {
  n = n_;
  ptr.assign(1, 0);
  runs_ptr.assign(1, 0);
  col.clear(); m.clear(); c.clear(); k.clear(); runs.clear();
  for (int i = 0; i < n; ++i) {
    int32_t a = mp[i], b = rp[i];
    while (a < mp[i + 1] || b < rp[i + 1]) {
      int32_t ja = a < mp[i + 1] ? mc[a] : INT32_MAX, jb = b < rp[i + 1] ? rc[b] : INT32_MAX;
      int32_t j = std::min(ja, jb);
      col.push_back(j);
      m.push_back(ja == j ? mv[a++] : 0.0);
      if (jb == j) { c.push_back(cv[b]); k.push_back(kv[b]); ++b; }
      else { c.push_back(0.0); k.push_back(0.0); }
    }
    int32_t p1 = (int32_t)col.size();
    for (int32_t p = ptr.back(); p < p1;) {
      int32_t e = p + 1;
      while (e < p1 && col[e] == col[e - 1] + 1) ++e;
      if (e - p >= 8) { runs.push_back(p); runs.push_back(e); }
      p = e;
    }
    ptr.push_back(p1);
    runs_ptr.push_back((int32_t)runs.size() / 2);
  }
  mck.resize(col.size());
  for (size_t p = 0; p < col.size(); ++p) mck[p] = v4d{m[p], c[p], k[p], 0.0};
  x3.resize(n);
}

void Csr3::mul(const double *a, const double *v, const double *q, double *Ma, double *Cv,
               double *Kq) const {
  if (runs.empty()) {
    // the three sums side by side in one vector register, entry by entry in order
    for (int j = 0; j < n; ++j) x3[j] = v4d{a[j], v[j], q[j], 0.0};
    for (int i = 0; i < n; ++i) {
      v4d acc = {0.0, 0.0, 0.0, 0.0};
      for (int32_t p = ptr[i]; p < ptr[i + 1]; ++p) acc += mck[p] * x3[col[p]];
      Ma[i] = acc[0]; Cv[i] = acc[1]; Kq[i] = acc[2];
    }
    return;
  }
  for (int i = 0; i < n; ++i) {
    double sm = 0.0, sc = 0.0, sk = 0.0;
    int32_t p = ptr[i];
    for (int32_t r = runs_ptr[i]; r < runs_ptr[i + 1]; ++r) {
      const int32_t rb = runs[2 * r], re = runs[2 * r + 1];
      for (; p < rb; ++p) {
        const int32_t j = col[p];
        sm += m[p] * a[j]; sc += c[p] * v[j]; sk += k[p] * q[j];
      }
      const int32_t j0 = col[rb], len = re - rb;
      const double *mm = &m[rb], *cc = &c[rb], *kk = &k[rb];
      double tm = 0.0, tc = 0.0, tk = 0.0;
#pragma omp simd reduction(+ : tm, tc, tk)
      for (int32_t t = 0; t < len; ++t) {
        tm += mm[t] * a[j0 + t]; tc += cc[t] * v[j0 + t]; tk += kk[t] * q[j0 + t];
      }
      sm += tm; sc += tc; sk += tk;
      p = re;
    }
    for (; p < ptr[i + 1]; ++p) {
      const int32_t j = col[p];
      sm += m[p] * a[j]; sc += c[p] * v[j]; sk += k[p] * q[j];
    }
    Ma[i] = sm; Cv[i] = sc; Kq[i] = sk;
  }
}

void Envelope::pattern(int n_, const int32_t *ptr, const int32_t *col) {
  n = n_;
  s.resize(n);
  for (int i = 0; i < n; ++i) s[i] = i;
  for (int i = 0; i < n; ++i)
    for (int32_t p = ptr[i]; p < ptr[i + 1]; ++p) {
      int j = col[p];
      if (j < i) s[i] = std::min(s[i], j);
      else if (j > i) s[j] = std::min(s[j], i);
    }
  off.resize(n + 1);
  off[0] = 0;
  for (int i = 0; i < n; ++i) off[i + 1] = off[i] + (i - s[i]);
}

// A = cK K + cC C + cM M on the base pattern; factor in place.
bool Envelope::factor(const int32_t *ptr, const int32_t *col, const double *k, const double *c,
                      const double *m, double cK, double cC, double cM) {
  L.assign(off[n], 0.0);
  U.assign(off[n], 0.0);
  D.assign(n, 0.0);
  for (int i = 0; i < n; ++i)
    for (int32_t p = ptr[i]; p < ptr[i + 1]; ++p) {
      int j = col[p];
      double a = cK * k[p] + cC * c[p] + cM * m[p];   // cK = 1: k[p] exactly
      if (j < i) L[off[i] + (j - s[i])] += a;
      else if (j > i) U[off[j] + (i - s[j])] += a;
      else D[i] += a;
    }
  double dmax = 0.0;
  for (int i = 0; i < n; ++i) dmax = std::max(dmax, std::fabs(D[i]));
  for (int i = 0; i < n; ++i) {
    double *Li = &L[off[i]];
    double *Ui = &U[off[i]];
    int si = s[i];
    for (int j = si; j < i; ++j) {
      int sj = s[j];
      int k0 = std::max(si, sj);
      const double *Lj = &L[off[j]];
      const double *Uj = &U[off[j]];
      double sl = Li[j - si], su = Ui[j - si];
      for (int kk = k0; kk < j; ++kk) {
        sl -= Li[kk - si] * Uj[kk - sj];
        su -= Lj[kk - sj] * Ui[kk - si];
      }
      Ui[j - si] = su;              // U[j][i]
      Li[j - si] = sl / D[j];       // L[i][j]
    }
    double dd = D[i];
    for (int kk = si; kk < i; ++kk) dd -= Li[kk - si] * Ui[kk - si];
    if (!(std::fabs(dd) > 1e-13 * dmax)) return ok = false;
    D[i] = dd;
  }
  Dinv.resize(n);
  for (int i = 0; i < n; ++i) Dinv[i] = 1.0 / D[i];
  return ok = true;
}

void Envelope::solve(double *x) const {
  for (int i = 0; i < n; ++i) {
    const double *Li = &L[off[i]];
    int si = s[i];
    double acc = x[i];
    for (int kk = si; kk < i; ++kk) acc -= Li[kk - si] * x[kk];
    x[i] = acc;
  }
  for (int j = n - 1; j >= 0; --j) {
    double xj = x[j] * Dinv[j];
    x[j] = xj;
    const double *Uj = &U[off[j]];
    int sj = s[j];
    for (int kk = sj; kk < j; ++kk) x[kk] -= Uj[kk - sj] * xj;
  }
}

bool SmallLU::factor(int m_, const Vec &A) {
  m = m_;
  a = A;
  piv.resize(m);
  for (int k = 0; k < m; ++k) {
    int p = k;
    double best = std::fabs(a[k * m + k]);
    for (int i = k + 1; i < m; ++i)
      if (std::fabs(a[i * m + k]) > best) { best = std::fabs(a[i * m + k]); p = i; }
    piv[k] = p;
    if (!(best > 0.0)) return false;
    if (p != k)
      for (int j = 0; j < m; ++j) std::swap(a[k * m + j], a[p * m + j]);
    double inv = 1.0 / a[k * m + k];
    for (int i = k + 1; i < m; ++i) {
      double l = a[i * m + k] * inv;
      a[i * m + k] = l;
      for (int j = k + 1; j < m; ++j) a[i * m + j] -= l * a[k * m + j];
    }
  }
  return true;
}

void SmallLU::solve(double *b) const {
  for (int k = 0; k < m; ++k) {
    if (piv[k] != k) std::swap(b[k], b[piv[k]]);
    for (int i = k + 1; i < m; ++i) b[i] -= a[i * m + k] * b[k];
  }
  for (int i = m - 1; i >= 0; --i) {
    double acc = b[i];
    for (int j = i + 1; j < m; ++j) acc -= a[i * m + j] * b[j];
    b[i] = acc / a[i * m + i];
  }
}

}  // namespace gk
