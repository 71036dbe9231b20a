// GEARS kernel: linear algebra. Sparse rows and matrices (the spec's rows, M, C and K in
// CSR), the envelope LU of the Woodbury solver's base and the small dense LU of its
// capacitance matrices (linalg.cpp); the factorizations of K_eff are solver.h's.
#ifndef GEARS_KERNEL_LINALG_H
#define GEARS_KERNEL_LINALG_H

#include <cstdint>
#include <vector>

#include "gears_kernel.h"
#include "numeric.h"

namespace gk {

// A sparse row w: the products w . x of the force laws, the signals and the rank-one
// terms, and the updates y += a w of the housed bearings' terms.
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
  // Inlined wherever it is called: the force laws and the housed bearings' terms call it
  // a few times per DOF and iteration, and a call costs as much as a short row's sum.
  __attribute__((always_inline)) double dot(const double *x) const {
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

// The spec's sparse rows (row r: entries row_ptr[r] .. row_ptr[r+1]-1), handed out as
// Row views with their runs found once per row.
class RowTable {
 public:
  void init(const gk_spec &sp);
  Row row(int32_t r);      // throws Refusal for an index outside the table

 private:
  const gk_spec *sp_ = nullptr;
  std::vector<std::vector<int32_t>> runs_;   // per row, see Row::runs ({-1}: none)
};

// Rows of one element aligned on the union of their indices, so that vector expressions
// such as ``f_n -= total * w_force - spring * grad`` run element by element as in numpy.
struct Union {
  std::vector<int32_t> idx;
  std::vector<Vec> cols;      // one aligned value array per row
  void build(const std::vector<Row> &rows);
};

// A CSR pattern of the spec (values kept beside it).
struct Csr {
  int32_t n = 0;
  const int32_t *ptr = nullptr, *col = nullptr;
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
             const int32_t *rp, const int32_t *rc, const double *cv, const double *kv);
  void mul(const double *a, const double *v, const double *q, double *Ma, double *Cv,
           double *Kq) const;
};

// A rank-one term K_t += k u w^T, C_t += c u w^T: a housed bearing's direction (permanent)
// or an element's tangent in one of its discrete states (a slot of the Woodbury solver).
struct Slot {
  Row u, w;
  double k = 0.0, c = 0.0;
};

// Envelope LU without pivoting. Lower part by rows and upper part by columns, each from
// the envelope start s[i] to i-1.
struct Envelope {
  int n = 0;
  std::vector<int32_t> s;         // envelope start of row/column i
  std::vector<int64_t> off;       // start of row i's lower (and column i's upper) segment
  Vec L, U, D, Dinv;
  bool ok = false;

  void pattern(int n_, const int32_t *ptr, const int32_t *col);
  int64_t size() const { return off[n]; }
  // A = cK K + cC C + cM M on the base pattern; factor in place.
  bool factor(const int32_t *ptr, const int32_t *col, const double *k, const double *c,
              const double *m, double cK, double cC, double cM);
  void solve(double *x) const;   // in place
};

// Small dense LU with partial pivoting (row-major), for the capacitance matrices.
struct SmallLU {
  int m = 0;
  Vec a;
  std::vector<int> piv;
  bool factor(int m_, const Vec &A);
  void solve(double *b) const;
};

}  // namespace gk

#endif
