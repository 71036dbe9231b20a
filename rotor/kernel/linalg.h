// GEARS kernel: sparse rows and matrices, the envelope LU, the small LU and the Woodbury
// factors (see run.h).
#ifndef GEARS_KERNEL_LINALG_H
#define GEARS_KERNEL_LINALG_H

#include <algorithm>
#include <climits>
#include <cstdint>
#include <vector>

#include "numeric.h"

namespace gk {

struct Row {
  const int32_t *idx = nullptr;
  const double *val = nullptr;
  int32_t n = 0;
  // runs of consecutive indices of 8 or more entries (the housing's modal columns of a
  // seat row): [begin, end) pairs into idx/val; the rest is summed entry by entry
  const int32_t *runs = nullptr;
  int32_t n_runs = 0;
  // exact mode: the whole row (length n_dense) and BLAS ddot, as numpy's ``w @ x``
  const double *dense = nullptr;
  int32_t n_dense = 0;
  double dot(const double *x) const {
    if (dense) return blas_dot(n_dense, dense, x);
    if (n_runs == 0) {
      double s = 0.0;
      for (int32_t k = 0; k < n; ++k) s += val[k] * x[idx[k]];
      return s;
    }
    double s = 0.0;
    int32_t k = 0;
    for (int32_t r = 0; r < n_runs; ++r) {
      const int32_t b = runs[2 * r], e = runs[2 * r + 1];
      for (; k < b; ++k) s += val[k] * x[idx[k]];
      const double *v = val + b, *xx = x + idx[b];
      const int32_t len = e - b;
      double t = 0.0;
#pragma omp simd reduction(+ : t)
      for (int32_t j = 0; j < len; ++j) t += v[j] * xx[j];
      s += t;
      k = e;
    }
    for (; k < n; ++k) s += val[k] * x[idx[k]];
    return s;
  }
  void axpy(double a, double *y) const {   // y += a * row
    for (int32_t k = 0; k < n; ++k) y[idx[k]] += a * val[k];
  }
  // y1 += a * row, y2 += b * row
  void axpy2(double a, double *y1, double b, double *y2) const {
    int32_t k = 0;
    for (int32_t r = 0; r < n_runs; ++r) {
      const int32_t rb = runs[2 * r], re = runs[2 * r + 1];
      for (; k < rb; ++k) { y1[idx[k]] += a * val[k]; y2[idx[k]] += b * val[k]; }
      double *z1 = y1 + idx[rb], *z2 = y2 + idx[rb];
      const double *v = val + rb;
      const int32_t len = re - rb;
#pragma omp simd
      for (int32_t j = 0; j < len; ++j) { z1[j] += a * v[j]; z2[j] += b * v[j]; }
      k = re;
    }
    for (; k < n; ++k) { y1[idx[k]] += a * val[k]; y2[idx[k]] += b * val[k]; }
  }
};

// M, C, K (or their residual parts) on the union of their patterns, one pass for M a,
// C v, K q: three independent sums per row. Runs of 8 or more consecutive columns (the
// housing's block of a dense coupling) are summed as vectors.
typedef double v4d __attribute__((vector_size(32)));

struct Csr3 {
  int n = 0;
  std::vector<int32_t> ptr, col, runs_ptr, runs;
  Vec m, c, k;
  std::vector<v4d> mck;            // (m, c, k, 0) of each entry
  mutable std::vector<v4d> x3;     // (a, v, q, 0) of each DOF
  void build(int n_, const int32_t *mp, const int32_t *mc, const double *mv,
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
  void mul(const double *a, const double *v, const double *q, double *Ma, double *Cv,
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
};

// Rows of one element aligned on the union of their indices, so that vector expressions
// such as ``f_n -= total * w_force - spring * grad`` run element by element as in numpy.
struct Union {
  std::vector<int32_t> idx;
  std::vector<Vec> cols;      // one aligned value array per row
  void build(const std::vector<Row> &rows) {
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
};

struct Csr {
  int32_t n = 0;
  const int32_t *ptr = nullptr, *col = nullptr;
};

// ---------------------------------------------------------------- envelope LU (no pivoting)
// Lower part by rows and upper part by columns, each from the envelope start s[i] to i-1.
struct Envelope {
  int n = 0;
  std::vector<int32_t> s;         // envelope start of row/column i
  std::vector<int64_t> off;       // start of row i's lower (and column i's upper) segment
  Vec L, U, D, Dinv;
  bool ok = false;

  void pattern(int n_, const int32_t *ptr, const int32_t *col) {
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
  int64_t size() const { return off[n]; }

  // A = K + cC C + cM M on the base pattern; factor in place.
  bool factor(const int32_t *ptr, const int32_t *col, const double *k, const double *c,
              const double *m, double cC, double cM) {
    L.assign(off[n], 0.0);
    U.assign(off[n], 0.0);
    D.assign(n, 0.0);
    for (int i = 0; i < n; ++i)
      for (int32_t p = ptr[i]; p < ptr[i + 1]; ++p) {
        int j = col[p];
        double a = k[p] + cC * c[p] + cM * m[p];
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

  void solve(double *x) const {   // in place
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
};

// Small dense LU with partial pivoting (row-major), for the capacitance matrices.
struct SmallLU {
  int m = 0;
  Vec a;
  std::vector<int> piv;
  bool factor(int m_, const Vec &A) {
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
  void solve(double *b) const {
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
};

// Per dt: the base factorization and A^-1 u of every candidate rank-one column.
struct DtContext {
  double dt = 0.0, cC = 0.0, cM = 0.0;
  Envelope env;
  const int32_t *perm = nullptr;   // base row k is DOF perm[k]
  mutable Vec work;
  bool ok = false;
  void solve(double *x) const {    // x = A^-1 x
    const int n = env.n;
    for (int k = 0; k < n; ++k) work[k] = x[perm[k]];
    env.solve(work.data());
    for (int k = 0; k < n; ++k) x[perm[k]] = work[k];
  }
  std::vector<Vec> Z;        // A^-1 u_j
  Vec G;                     // w_i . Z_j, r x r row-major
};

struct Factor {
  bool dense = true;
  // dense
  Vec lu;                    // column-major n x n
  std::vector<int> ipiv;
  // Woodbury
  DtContext *ctx = nullptr;
  std::vector<int32_t> cols; // active candidate columns
  SmallLU cap;
  std::vector<Vec> Q;        // Z_J Cap^-1, by columns
};

}  // namespace gk

#endif
