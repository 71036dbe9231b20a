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

#include "gears_kernel.h"

#include <algorithm>
#include <climits>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

extern "C" {
void dgetrf_(const int *m, const int *n, double *a, const int *lda, int *ipiv, int *info);
void dgetrs_(const char *trans, const int *n, const int *nrhs, const double *a,
             const int *lda, const int *ipiv, double *b, const int *ldb, int *info,
             size_t trans_len);
double ddot_(const int *n, const double *x, const int *incx, const double *y, const int *incy);
void dgemv_(const char *trans, const int *m, const int *n, const double *alpha, const double *a,
            const int *lda, const double *x, const int *incx, const double *beta, double *y,
            const int *incy, size_t trans_len);
}

namespace {

constexpr double TWO_PI = 2.0 * M_PI;
constexpr double EPS = 2.220446049250313e-16;

using Vec = std::vector<double>;

// numpy's own arithmetic, for the exact mode: a 1-D @ 1-D product is BLAS ddot, a C-ordered
// (n, n) @ (n,) product is dgemv('T') on the row-major array (what numpy's matmul calls).
inline double blas_dot(int n, const double *x, const double *y) {
  const int one = 1;
  return ddot_(&n, x, &one, y, &one);
}
inline void blas_mv(int n, const double *A, const double *x, double *y) {
  const int one = 1;
  const double a = 1.0, b = 0.0;
  dgemv_("T", &n, &n, &a, A, &n, x, &one, &b, y, &one, 1);
}

// numpy's pairwise summation (np.add.reduce of a contiguous float64 array), for np.mean.
double np_pairwise_sum(const double *a, int64_t n) {
  if (n < 8) {
    double r = 0.0;
    for (int64_t i = 0; i < n; ++i) r += a[i];
    return r;
  }
  if (n <= 128) {
    double r[8];
    for (int j = 0; j < 8; ++j) r[j] = a[j];
    int64_t i = 8;
    for (; i < n - (n % 8); i += 8)
      for (int j = 0; j < 8; ++j) r[j] += a[i + j];
    double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (; i < n; ++i) res += a[i];
    return res;
  }
  int64_t n2 = n / 2;
  n2 -= n2 % 8;
  return np_pairwise_sum(a, n2) + np_pairwise_sum(a + n2, n - n2);
}

double now_s() {
  using clock = std::chrono::steady_clock;
  return std::chrono::duration<double>(clock::now().time_since_epoch()).count();
}

// Python's float modulo: the result has the divisor's sign.
inline double py_mod(double x, double y) {
  double m = std::fmod(x, y);
  if (m != 0.0) {
    if ((y < 0.0) != (m < 0.0)) m += y;
  } else {
    m = std::copysign(0.0, y);
  }
  return m;
}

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

struct PitchError {
  int kind = 0;          // 0 none, 1 paper, 2 sinusoid, 3 table
  double e = 0.0, phase = 0.0;
  const double *table = nullptr;
  int32_t n = 0;
  // E(theta) [m] and dE/dtheta (rotor/gear.py PitchError.__call__)
  void eval(double theta, double &E, double &dE) const {
    if (kind == 0 || (kind != 3 && e == 0.0)) { E = 0.0; dE = 0.0; return; }
    if (kind == 1) {     // the jump SAWTOOTH_JUMP_GUARD_RAD below each turn, as gear.py
      double x = py_mod(theta, TWO_PI);
      if (x > TWO_PI - 1e-9) x -= TWO_PI;
      E = e * x / TWO_PI; dE = e / TWO_PI; return;
    }
    if (kind == 2) { E = e * std::sin(theta + phase); dE = e * std::cos(theta + phase); return; }
    if (n == 0) { E = 0.0; dE = 0.0; return; }
    double x = py_mod(theta, TWO_PI) / TWO_PI * (double)n;
    if (!std::isfinite(x)) { E = NAN; dE = NAN; return; }
    double ix = std::trunc(x);
    int64_t k = ((int64_t)ix) % n;
    double c0 = table[k], c1 = table[(k + 1) % n];
    E = c0 + (x - ix) * (c1 - c0);
    dE = (c1 - c0) * (double)n / TWO_PI;
  }
};

// np.interp(x, xp, fp) for increasing xp, held constant beyond the ends.
double np_interp(double x, const double *xp, const double *fp, int32_t n) {
  if (std::isnan(x)) return x;
  if (n == 1) return fp[0];
  if (x < xp[0]) return fp[0];
  if (x > xp[n - 1]) return fp[n - 1];
  if (x == xp[n - 1]) return fp[n - 1];
  int32_t lo = 0, hi = n - 1;      // xp[lo] <= x < xp[hi]
  while (hi - lo > 1) {
    int32_t mid = (lo + hi) / 2;
    if (x >= xp[mid]) lo = mid; else hi = mid;
  }
  int32_t j = lo;
  if (xp[j] == x) return fp[j];
  double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
  double r = slope * (x - xp[j]) + fp[j];
  if (std::isnan(r)) {
    r = slope * (x - xp[j + 1]) + fp[j + 1];
    if (std::isnan(r) && fp[j] == fp[j + 1]) r = fp[j];
  }
  return r;
}

struct MotorLaw {
  int law = 0;           // 0 linear T_s (1 - omega / omega_0), 1 table
  double T_s = 0.0, omega_0 = 1.0, f_mains = 50.0, t_on = 0.0;
  bool pulsating = true;
  const double *speeds = nullptr, *torques = nullptr;
  int32_t n = 0;
  double torque(double t, double omega) const {
    if (t < t_on) return 0.0;
    double T0 = law == 0 ? T_s * (1.0 - omega / omega_0) : np_interp(omega, speeds, torques, n);
    if (!pulsating) return T0;
    return T0 * (1.0 - std::cos(4.0 * M_PI * f_mains * (t - t_on)));
  }
};

// A rank-one tangent term K_t += k u w^T, C_t += c u w^T; ``slot`` is its column in the
// Woodbury candidate list.
struct Slot {
  Row u, w;
  double k = 0.0, c = 0.0;
};

struct Element {
  int kind = 0;
  // rows
  Row r[8];
  Union un[2];
  PitchError ep, eg;
  MotorLaw motor;
  double d[GK_ND] = {0};
  int32_t slot[2] = {-1, -1};
  // gyroscopic CSR
  const int32_t *g_ptr = nullptr, *g_col = nullptr;
  const double *g_val = nullptr;
  const int32_t *speed = nullptr;
  int32_t n_speed = 0;
  const double *g_dense = nullptr;   // exact mode
  bool has_a = false;
  int32_t state_bits = 0;   // how many discrete-state bits it owns
  int32_t state_off = 0;    // where they are in the state key
};

struct SigOp {
  int kind = 0;
  int32_t i[GK_NI] = {0};
  double d[GK_ND] = {0};
  Row r[3];
};

struct Csr {
  int32_t n = 0;
  const int32_t *ptr = nullptr, *col = nullptr;
};

struct State {
  double t = 0.0;
  Vec q, v, a, fn;
  Vec Cv, Kq;        // C v and K q, kept from the step's last residual for the audit
  void resize(int n) {
    q.assign(n, 0.0); v.assign(n, 0.0); a.assign(n, 0.0); fn.assign(n, 0.0);
    Cv.assign(n, 0.0); Kq.assign(n, 0.0);
  }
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

  Row row(int32_t r) {
    Row x;
    x.idx = sp.row_idx + sp.row_ptr[r];
    x.val = sp.row_val + sp.row_ptr[r];
    x.n = sp.row_ptr[r + 1] - sp.row_ptr[r];
    if (row_runs.size() != (size_t)sp.n_rows) row_runs.assign(sp.n_rows, {});
    std::vector<int32_t> &runs = row_runs[r];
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
      x.dense = sp.dense_rows + (size_t)r * n;
      x.n_dense = n;
    }
    return x;
  }

  // ------------------------------------------------------------------------ forces
  // f_c, f_n at (t, q, v) as RotorModel.forces; sets the discrete-state bits.
  void forces(double t, const double *q, const double *v, double *f_c, double *f_n,
              uint8_t *sbits) {
    std::fill(f_c, f_c + n, 0.0);
    std::fill(f_n, f_n + n, 0.0);
    for (Element &e : nl) {
      switch (e.kind) {
        case GK_UNBALANCE: {
          double theta = e.r[0].dot(q) + e.d[1];
          double omega = e.r[0].dot(v);
          double F = e.d[0] * omega * omega;
          double Fc = F * std::cos(theta), Fs = F * std::sin(theta);
          const Union &u = e.un[0];
          const double *w2 = u.cols[0].data(), *w3 = u.cols[1].data();
          for (size_t k = 0; k < u.idx.size(); ++k) f_n[u.idx[k]] += Fc * w2[k] + Fs * w3[k];
          break;
        }
        case GK_BILINEAR: {
          // the branch: +1 beyond the knee on the positive side, -1 on the negative side,
          // 0 inside; the outer branches are distinct states (same tangent)
          double ea = e.r[0].dot(q);
          const double knee = e.d[1];
          int branch = ea - knee > 0.0 ? 1 : (-ea - knee > 0.0 ? -1 : 0);
          sbits[e.state_off] = (uint8_t)(branch == 0 ? 0 : (branch > 0 ? 1 : 2));
          if (branch) {
            double f = std::copysign(e.d[0] * (std::fabs(ea) - knee), ea);
            const Row &w = e.r[0];
            for (int32_t k = 0; k < w.n; ++k) f_c[w.idx[k]] -= f * w.val[k];
          }
          break;
        }
        case GK_QUADLOSS: {
          double omega = e.r[0].dot(v);
          double T = e.d[0] * omega * std::fabs(omega);
          const Row &w = e.r[0];
          for (int32_t k = 0; k < w.n; ++k) f_n[w.idx[k]] -= T * w.val[k];
          break;
        }
        case GK_MOTOR: {
          double T = e.motor.torque(t, e.r[0].dot(v));
          const Row &w = e.r[0];
          for (int32_t k = 0; k < w.n; ++k) f_n[w.idx[k]] += T * w.val[k];
          break;
        }
        case GK_MOTOR_REACTION: {
          double T = e.motor.torque(t, e.r[0].dot(v));
          const Row &u = e.r[1];
          for (int32_t k = 0; k < u.n; ++k) f_n[u.idx[k]] -= T * u.val[k];
          break;
        }
        case GK_GYRO: {
          // omega = v[speed_dofs].mean(); f_n -= omega * (G @ v)
          double *vs = tmp.data();
          for (int32_t k = 0; k < e.n_speed; ++k) vs[k] = v[e.speed[k]];
          double omega = np_pairwise_sum(vs, e.n_speed) / (double)e.n_speed;
          if (sp.exact) {
            blas_mv(n, e.g_dense, v, tmp.data());
            for (int i = 0; i < n; ++i) f_n[i] -= omega * tmp[i];
            break;
          }
          for (int i = 0; i < n; ++i) {
            int32_t p0 = e.g_ptr[i], p1 = e.g_ptr[i + 1];
            if (p0 == p1) continue;
            double g = 0.0;
            for (int32_t p = p0; p < p1; ++p) g += e.g_val[p] * v[e.g_col[p]];
            f_n[i] -= omega * g;
          }
          break;
        }
        case GK_GEAR:
          gear_forces(e, q, v, f_c, f_n, sbits);
          break;
      }
    }
  }

  void gear_errors(const Element &e, const double *q, double &E, double &sp_, double &sg) const {
    double Ep, dEp, Eg, dEg;
    e.ep.eval(e.r[5].dot(q), Ep, dEp);
    e.eg.eval(e.d[3] * e.r[6].dot(q), Eg, dEg);
    E = Ep - Eg;
    sp_ = dEp;
    sg = -e.d[3] * dEg;
  }

  // Union columns of flank i: 0 pen, 1 w_theta_p, 2 w_theta_g, 3 force.
  void gear_forces(Element &e, const double *q, const double *v, double *f_c, double *f_n,
                   uint8_t *sbits) {
    double E, sp_, sg;
    gear_errors(e, q, E, sp_, sg);
    const double k = e.d[0], c = e.d[1], B0 = e.d[2];
    for (int i = 0; i < 2; ++i) {
      double sign = i == 0 ? 1.0 : -1.0;
      double dpen = e.r[i].dot(q) + sign * E - B0;
      sbits[e.state_off + i] = 0;
      if (dpen <= 0.0) continue;
      const Union &u = e.un[i];
      const size_t m = u.idx.size();
      const double *pen = u.cols[0].data(), *wtp = u.cols[1].data(), *wtg = u.cols[2].data(),
                   *wf = u.cols[3].data();
      double *grad = tmp2.data();
      bool plain = sp_ == 0.0 && sg == 0.0;
      double gv = 0.0;
      for (size_t kk = 0; kk < m; ++kk) {
        grad[kk] = plain ? pen[kk] : pen[kk] + sign * (sp_ * wtp[kk] + sg * wtg[kk]);
        gv += grad[kk] * v[u.idx[kk]];
      }
      if (sp.exact) gv = dense_grad_dot(u, grad, v);
      double spring = k * dpen;
      double total = std::max(spring + c * gv, 0.0);
      for (size_t kk = 0; kk < m; ++kk) {
        f_c[u.idx[kk]] -= spring * grad[kk];
        f_n[u.idx[kk]] -= total * wf[kk] - spring * grad[kk];
      }
      sbits[e.state_off + i] = total > 0.0;
    }
  }

  // exact mode: grad @ v over the whole row, as numpy does
  double dense_grad_dot(const Union &u, const double *grad, const double *v) {
    double *g = dense_tmp.data();
    std::fill(g, g + n, 0.0);
    for (size_t kk = 0; kk < u.idx.size(); ++kk) g[u.idx[kk]] = grad[kk];
    return blas_dot(n, g, v);
  }

  // 0.5 q K q + the nonlinear potentials (RotorModel.potential); Kq = K q
  double potential(const double *q, const double *Kq) {
    double s = 0.0;
    if (sp.exact) {
      double *h = dense_tmp.data();
      for (int i = 0; i < n; ++i) h[i] = 0.5 * q[i];
      s = blas_dot(n, h, Kq);
    } else {
      for (int i = 0; i < n; ++i) s += (0.5 * q[i]) * Kq[i];
    }
    double Vn = 0.0;
    for (const Element &e : nl) {
      if (e.kind == GK_BILINEAR) {
        double over = std::fabs(e.r[0].dot(q)) - e.d[1];
        Vn += over > 0 ? 0.5 * e.d[0] * over * over : 0.0;
      } else if (e.kind == GK_GEAR) {
        double E, sp_, sg;
        gear_errors(e, q, E, sp_, sg);
        double Vg = 0.0;
        for (int i = 0; i < 2; ++i) {
          double sign = i == 0 ? 1.0 : -1.0;
          double dpen = e.r[i].dot(q) + sign * E - e.d[2];
          if (dpen > 0.0) Vg += 0.5 * e.d[0] * (dpen * dpen);
        }
        Vn += Vg;
      }
    }
    return s + Vn;
  }

  double energy(const State &s) {
    double vmv = 0.0;
    if (sp.exact) {
      blas_mv(n, sp.dense_m, s.v.data(), tmp.data());
      for (int i = 0; i < n; ++i) tmp2[i] = 0.5 * s.v[i];
      vmv = blas_dot(n, tmp2.data(), tmp.data());
    } else {
      for (int i = 0; i < n; ++i) {
        double mv = 0.0;
        for (int32_t p = M.ptr[i]; p < M.ptr[i + 1]; ++p) mv += sp.m_val[p] * s.v[M.col[p]];
        vmv += (0.5 * s.v[i]) * mv;
      }
    }
    return vmv + potential(s.q.data(), s.Kq.data());
  }

  // ---------------------------------------------------------------------- factors
  std::string make_key(double dt) const {
    std::string key(sizeof(double) + bits.size(), '\0');
    std::memcpy(&key[0], &dt, sizeof(double));
    if (!bits.empty()) std::memcpy(&key[sizeof(double)], bits.data(), bits.size());
    return key;
  }

  // The active tangent slots of the current state, in the Python tangent order.
  void active_slots(std::vector<int32_t> &out) const {
    out.clear();
    for (const Element &e : nl) {
      if (e.kind == GK_BILINEAR && bits[e.state_off]) out.push_back(e.slot[0]);
      if (e.kind == GK_GEAR)
        for (int i = 0; i < 2; ++i)
          if (bits[e.state_off + i]) out.push_back(e.slot[i]);
    }
  }

  void dense_factor(Factor &f, double dt) {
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

  DtContext *context(double dt) {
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

  bool woodbury_factor(Factor &f, double dt) {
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
  bool verify(Factor &f, double dt) {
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

  Factor *factor(double dt) {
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

  void solve(const Factor &f, double *x) {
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
  void linear_terms(const double *a, const double *v, const double *q, double *Ma, double *Cv,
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

  // Round-off level of residual entry i (NewmarkStepper._roundoff): 64 eps times the size
  // of the terms before they cancel, |M| acc + |C| |v1| + |K| (|q0| + |delta|), with the
  // whole matrices' entries.
  // The sizes are formed here, entry by entry, from the step's state (ro_*).
  double roundoff(int i) const {
    if (sp.exact) return ro[i];
    double rM = 0.0, rC = 0.0, rK = 0.0;
    for (int32_t p = M.ptr[i]; p < M.ptr[i + 1]; ++p) {
      const int32_t j = M.col[p];
      const double acc_j = (std::fabs(delta[j]) + ro_dt * std::fabs(ro_v0[j])) / ro_bdt2 +
                           ro_acc_a * std::fabs(ro_a0[j]);
      rM += absM[p] * acc_j;
    }
    for (int32_t p = CK.ptr[i]; p < CK.ptr[i + 1]; ++p) {
      const int32_t j = CK.col[p];
      rC += absC[p] * std::fabs(v1[j]);
      rK += absK[p] * (std::fabs(ro_q0[j]) + std::fabs(delta[j]));
    }
    return 64 * EPS * (rM + rC + rK);
  }
  // the step the round-off sizes refer to
  const double *ro_q0 = nullptr, *ro_v0 = nullptr, *ro_a0 = nullptr;
  double ro_dt = 0.0, ro_bdt2 = 1.0, ro_acc_a = 0.0;

  // Whether an entry of group gi above ``level`` stays above its round-off level.
  bool above_roundoff(int gi, double level) const {
    for (int32_t i : group_rows[gi]) {
      const double ar = std::fabs(r[i]);
      if (ar > level && ar > roundoff(i)) return true;
    }
    return false;
  }

  // ------------------------------------------------------------------- one step
  // Newmark's step from s0 over dt into s1; returns 0 (converged, *iters set), 1
  // (non-finite unbalanced force) or 2 (no convergence).
  int step(const State &s0, double dt, State &s1, int &iters) {
    const double b = sp.beta, g = sp.gamma;
    const double t1 = s0.t + dt;
    const double bdt2 = b * dt * dt;
    const double c_a = 0.5 / b - 1.0;
    const double half_dt2 = 0.5 * dt * dt;
    const double acc_a = 0.5 / b;
    const double *q0 = s0.q.data(), *v0 = s0.v.data(), *a0 = s0.a.data();
    ro_q0 = q0; ro_v0 = v0; ro_a0 = a0; ro_dt = dt; ro_bdt2 = bdt2; ro_acc_a = acc_a;
    for (int i = 0; i < n; ++i) delta[i] = dt * v0[i] + half_dt2 * a0[i];
    bool have_corr = false;
    const int G = sp.n_groups;
    for (int it = 0; it <= sp.max_iterations; ++it) {
      for (int i = 0; i < n; ++i) {
        q1[i] = q0[i] + delta[i];
        a1[i] = (delta[i] - dt * v0[i]) / bdt2 - c_a * a0[i];
        v1[i] = v0[i] + dt * ((1.0 - g) * a0[i] + g * a1[i]);
      }
      if (sp.exact)
        for (int i = 0; i < n; ++i) {
          acc[i] = (std::fabs(delta[i]) + dt * std::fabs(v0[i])) / bdt2 + acc_a * std::fabs(a0[i]);
          qs[i] = std::fabs(q0[i]) + std::fabs(delta[i]);
          absv[i] = std::fabs(v1[i]);
        }
      forces(t1, q1.data(), v1.data(), fc.data(), fn.data(), bits.data());
      linear_terms(a1.data(), v1.data(), q1.data(), Ma_it.data(), Cv_it.data(), Kq_it.data());
      if (sp.exact) {
        // 64 eps (|M| @ acc + |C| @ |v1| + |K| @ q_size), as numpy evaluates it
        blas_mv(n, sp.dense_am, acc.data(), ro.data());
        blas_mv(n, sp.dense_ac, absv.data(), tmp.data());
        blas_mv(n, sp.dense_ak, qs.data(), dense_tmp.data());
        for (int i = 0; i < n; ++i) ro[i] = 64 * EPS * (ro[i] + tmp[i] + dense_tmp[i]);
      }
      bool finite = true;
      for (int gi = 0; gi < G; ++gi) {
        g_res[gi] = 0.0; g_scale[gi] = 0.0; g_corr[gi] = 0.0; g_delta[gi] = 0.0;
      }
      for (int i = 0; i < n; ++i) {
        const double Ma = Ma_it[i], Cv = Cv_it[i], Kq = Kq_it[i];
        double ri = fc[i] + fn[i] - Ma - Cv - Kq;
        if (!std::isfinite(ri)) finite = false;
        r[i] = ri;
        double sc = std::max(std::max(std::max(std::fabs(fc[i]), std::fabs(fn[i])),
                                      std::max(std::fabs(Ma), std::fabs(Cv))), std::fabs(Kq));
        int gi = sp.group[i];
        g_res[gi] = std::max(g_res[gi], std::fabs(ri));     // before the round-off floor
        if (sc > g_scale[gi]) g_scale[gi] = sc;
        if (have_corr) {
          g_corr[gi] = std::max(g_corr[gi], std::fabs(corr[i]));
          g_delta[gi] = std::max(g_delta[gi], std::fabs(delta[i]));
        }
      }
      if (!finite) {
        why_kind = 1; why_t1 = t1; why_dt = dt;
        return 1;
      }
      // The relative test per DOF group (NewmarkStepper._converged). A residual entry at
      // or below its round-off level counts as zero; that level is computed only for the
      // entries that could decide the test (above 1e-3 of the tolerance), which gives the
      // same answer as flooring every entry first.
      bool ok = true;
      for (int gi = 0; gi < G && ok; ++gi) {
        double s = g_scale[gi];
        double fl = std::max(floors[gi], 1e-6 * s);
        double tol = sp.rtol * std::max(s, fl) + 1e-300;
        if (g_res[gi] > tol && above_roundoff(gi, tol)) ok = false;
        else if (have_corr && g_corr[gi] > sp.rtol * g_delta[gi] && g_res[gi] > 1e-3 * tol &&
                 above_roundoff(gi, 1e-3 * tol))
          ok = false;
      }
      if (ok) {
        for (int gi = 0; gi < G; ++gi) floors[gi] = std::max(floors[gi], 1e-6 * g_scale[gi]);
        s1.t = t1;
        s1.q = q1;
        s1.v = v1;
        s1.a = a1;
        s1.fn = fn;
        s1.Cv = Cv_it;
        s1.Kq = Kq_it;
        iters = it;
        return 0;
      }
      if (it == sp.max_iterations) break;
      Factor *f = factor(dt);
      for (int i = 0; i < n; ++i) corr[i] = r[i];
      solve(*f, corr.data());
      for (int i = 0; i < n; ++i) delta[i] = delta[i] + corr[i];
      have_corr = true;
    }
    why_kind = 2; why_t1 = t1; why_dt = dt;
    return 2;
  }

  // integrate's _advance: one step, or two half steps (recursively) when it fails.
  // Returns true on success; on failure sets the failure fields of st.
  bool advance(const State &s, double dt, int halvings_left, int depth, State &out,
               int64_t &iterations, int64_t &halvings) {
    int its = 0;
    int code = step(s, dt, out, its);
    if (code == 0) {
      iterations += its;
      return true;
    }
    if (halvings_left == 0) {
      st.fail_kind = 1;
      st.fail_t = s.t;
      st.fail_dt = dt;
      st.fail_depth = depth;
      st.why_kind = why_kind;
      st.why_t1 = why_t1;
      st.why_dt = why_dt;
      return false;
    }
    ++halvings;
    double half = 0.5 * dt;
    State &mid = pool[depth];
    if (!advance(s, half, halvings_left - 1, depth + 1, mid, iterations, halvings)) return false;
    return advance(mid, half, halvings_left - 1, depth + 1, out, iterations, halvings);
  }

  // ------------------------------------------------------------------- recording
  static bool due(double t, double next_t) { return t >= next_t - 1e-12 * std::max(1.0, t); }

  void record(const State &s, int iterations) {
    if (sp.state_interval > 0.0 && due(s.t, next_state)) {
      next_state = s.t + sp.state_interval;
      if (st.n_states < sp.state_cap) {
        sp.state_t_out[st.n_states] = s.t;
        std::memcpy(sp.state_q_out + st.n_states * n, s.q.data(), sizeof(double) * n);
        ++st.n_states;
      }
    }
    if (sp.sample_interval > 0.0 && !due(s.t, next_sample)) return;
    next_sample = s.t + sp.sample_interval;
    if (st.n_samples >= sp.sig_cap) return;
    double *out = sample_row.data();
    int col = 0;
    const double *q = s.q.data(), *v = s.v.data(), *a = s.a.data();
    for (const SigOp &op : sig) {
      switch (op.kind) {
        case GK_SIG_TIME: out[col++] = s.t; break;
        case GK_SIG_ITER: out[col++] = (double)iterations; break;
        case GK_SIG_MEAN_V: {   // v[idx].mean()
          const int32_t *ix = sp.ipool + op.i[1];
          double *vs = tmp.data();
          for (int32_t k = 0; k < op.i[2]; ++k) vs[k] = v[ix[k]];
          out[col++] = np_pairwise_sum(vs, op.i[2]) / (double)op.i[2];
          break;
        }
        case GK_SIG_ROW: {
          const double *x = op.i[2] == 0 ? q : (op.i[2] == 1 ? v : a);
          out[col++] = op.r[0].dot(x);
          break;
        }
        case GK_SIG_BEARING:
          col += bearing_signals(op.r, op.d, op.i[4] != 0, q, v, out + col);
          break;
        case GK_SIG_ELEMENT:
          col += element_signals(nl[op.i[1]], s.t, q, v, a, out + col);
          break;
      }
    }
    // column-major: each signal's samples are contiguous
    for (int j = 0; j < sp.n_signals; ++j)
      sp.sig_out[(size_t)j * sp.sig_cap + st.n_samples] = out[j];
    ++st.n_samples;
  }

  // bearing_<name>_axial_N, _radial2_N, _radial3_N, _axial_e_m (rotor/elements.py)
  // d: [2] k1, [3] k2, [4] a, [5] c_a, [6] k_r, [7] c_r
  static int bearing_signals(const Row *r, const double *d, bool has_a, const double *q,
                             const double *v, double *out) {
    double ea = r[0].dot(q), e2 = r[1].dot(q), e3 = r[2].dot(q);
    double k1 = d[2], k2 = d[3], a = d[4];
    double F;
    if (!has_a || std::fabs(ea) <= a) F = k1 * ea;
    else F = std::copysign(k1 * a + k2 * (std::fabs(ea) - a), ea);
    out[0] = F + d[5] * r[0].dot(v);
    out[1] = d[6] * e2 + d[7] * r[1].dot(v);
    out[2] = d[6] * e3 + d[7] * r[2].dot(v);
    out[3] = ea;
    return 4;
  }

  int element_signals(Element &e, double t, const double *q, const double *v, const double *a,
                      double *out) {
    switch (e.kind) {
      case GK_BILINEAR: return bearing_signals(e.r, e.d, e.has_a, q, v, out);
      case GK_QUADLOSS: {
        double omega = e.r[0].dot(v);
        out[0] = -e.d[0] * omega * std::fabs(omega);
        return 1;
      }
      case GK_MOTOR: out[0] = e.motor.torque(t, e.r[0].dot(v)); return 1;
      case GK_GEAR: {
        double E, sp_, sg;
        gear_errors(e, q, E, sp_, sg);
        double S = e.r[4].dot(q) + E;
        double B0 = e.d[2], k = e.d[0], c = e.d[1];
        double Bf = S - (e.r[0].dot(q) + E - B0);
        double Br = -S - (e.r[1].dot(q) - E - B0);
        double tot[2] = {0, 0}, damp[2] = {0, 0};
        for (int i = 0; i < 2; ++i) {
          double sign = i == 0 ? 1.0 : -1.0;
          double dpen = e.r[i].dot(q) + sign * E - B0;
          if (dpen <= 0.0) continue;
          const Union &u = e.un[i];
          const double *pen = u.cols[0].data(), *wtp = u.cols[1].data(), *wtg = u.cols[2].data();
          bool plain = sp_ == 0.0 && sg == 0.0;
          double gv = 0.0;
          double *grad = tmp2.data();
          for (size_t kk = 0; kk < u.idx.size(); ++kk) {
            grad[kk] = plain ? pen[kk] : pen[kk] + sign * (sp_ * wtp[kk] + sg * wtg[kk]);
            gv += grad[kk] * v[u.idx[kk]];
          }
          if (sp.exact) gv = dense_grad_dot(u, grad, v);
          double spring = k * dpen;
          double total = std::max(spring + c * gv, 0.0);
          tot[i] = total;
          damp[i] = total - spring;
        }
        double state = (tot[0] > 0 ? 1.0 : 0.0) - (tot[1] > 0 ? 1.0 : 0.0);
        out[0] = S;
        out[1] = Bf;
        out[2] = Br;
        out[3] = tot[0] - tot[1];
        out[4] = damp[0] - damp[1];
        out[5] = state;
        out[6] = e.r[5].dot(a);
        out[7] = e.r[6].dot(a);
        return 8;
      }
    }
    return 0;
  }

  // ------------------------------------------------------------------- the loop
  // EnergyAudit.update; returns the mechanical energy E of s1.
  double audit(const State &s0, const State &s1) {
    double dW = 0.0;
    if (sp.exact) {
      for (int i = 0; i < n; ++i) {
        double g0 = s0.fn[i] - s0.Cv[i], g1 = s1.fn[i] - s1.Cv[i];
        tmp[i] = 0.5 * (g0 + g1);
        tmp2[i] = s1.q[i] - s0.q[i];
      }
      dW = blas_dot(n, tmp.data(), tmp2.data());
    } else {
      for (int i = 0; i < n; ++i) {
        double g0 = s0.fn[i] - s0.Cv[i], g1 = s1.fn[i] - s1.Cv[i];
        dW += 0.5 * (g0 + g1) * (s1.q[i] - s0.q[i]);
      }
    }
    W += dW;
    W_in += std::max(dW, 0.0);
    double E = energy(s1);
    E_max = std::max(E_max, std::fabs(E));
    residual = E - E0 - W;
    residual_max = std::max(residual_max, std::fabs(residual));
    return E;
  }

  void publish() {
    st.t = cur.t;
    st.energy_residual_J = residual;
    st.energy_residual_max_J = residual_max;
    st.energy_scale_J = std::max(W_in, E_max);
    st.factorizations = factorizations;
    st.dense_fallbacks = dense_fallbacks;
  }

  int run(double budget) {
    double w0 = now_s();
    if (!started) {
      started = true;
      E0 = energy(cur);
      E_max = std::fabs(E0);
      record(cur, 0);
    }
    State next;
    next.resize(n);
    int64_t chunk = 0;
    while (!finished && !failed) {
      if (k_next > total_steps) { finished = true; break; }
      int64_t k = k_next;
      double h = k <= sp.n_steps ? sp.dt : sp.last_h;
      double t1 = k <= sp.n_steps ? sp.t0 + (double)k * sp.dt : sp.t_end;
      int64_t its = 0, halv = 0;
      if (!advance(cur, h, sp.max_halvings, 0, next, its, halv)) {
        failed = true;
        break;
      }
      next.t = t1;
      bool fin = true;
      for (int i = 0; i < n && fin; ++i)
        if (!std::isfinite(next.q[i]) || !std::isfinite(next.v[i])) fin = false;
      if (!fin) {
        st.fail_kind = 2;
        st.fail_t = t1;
        failed = true;
        break;
      }
      double E = audit(cur, next);
      if (!std::isfinite(E)) {
        st.fail_kind = 3;
        st.fail_t = t1;
        failed = true;
        break;
      }
      // EnergyAudit.gain: E over |E0| + the positive work put in
      double budget_J = std::fabs(E0) + W_in;
      double gain = budget_J > 0.0 ? E / budget_J : 0.0;
      if (gain > sp.energy_gain_limit) {
        st.fail_kind = 4;
        st.fail_t = t1;
        st.fail_E = E;
        st.fail_gain = gain;
        failed = true;
        break;
      }
      std::swap(cur, next);
      ++st.steps;
      st.iterations += its;
      st.halvings += halv;
      st.max_iterations = std::max<int32_t>(st.max_iterations, (int32_t)its);
      record(cur, (int)its);
      ++k_next;
      if (budget > 0 && ++chunk % 256 == 0 && now_s() - w0 > budget) break;
    }
    publish();
    st.state = failed ? 2 : (finished ? 1 : 0);
    st.wall_s += now_s() - w0;
    return st.state;
  }
};

bool build(Run &R, const gk_spec *spec, std::string &err) {
  R.sp = *spec;
  const gk_spec &sp = R.sp;
  const int n = R.n = sp.n;
  R.M.n = n; R.M.ptr = sp.m_ptr; R.M.col = sp.m_col;
  R.CK.n = n; R.CK.ptr = sp.ck_ptr; R.CK.col = sp.ck_col;
  R.absM.resize(sp.m_ptr[n]);
  for (int32_t p = 0; p < sp.m_ptr[n]; ++p) R.absM[p] = std::fabs(sp.m_val[p]);
  R.absC.resize(sp.ck_ptr[n]);
  R.absK.resize(sp.ck_ptr[n]);
  for (int32_t p = 0; p < sp.ck_ptr[n]; ++p) {
    R.absC[p] = std::fabs(sp.c_val[p]);
    R.absK[p] = std::fabs(sp.k_val[p]);
  }
  // permanent rank-one terms first (solver 1), then the elements' tangent slots
  R.n_perm = sp.solver == 1 ? sp.n_perm : 0;
  for (int32_t j = 0; j < R.n_perm; ++j) {
    Slot s;
    s.u = R.row(sp.perm_i[2 * j]);
    s.w = R.row(sp.perm_i[2 * j + 1]);
    s.k = sp.perm_d[2 * j];
    s.c = sp.perm_d[2 * j + 1];
    R.slots.push_back(s);
  }
  size_t max_union = 1;
  R.nl.resize(sp.n_nl);
  for (int32_t k = 0; k < sp.n_nl; ++k) {
    const int32_t *I = sp.nl_i + (size_t)k * GK_NI;
    const double *D = sp.nl_d + (size_t)k * GK_ND;
    Element &e = R.nl[k];
    e.kind = I[0];
    std::memcpy(e.d, D, sizeof(e.d));
    switch (e.kind) {
      case GK_UNBALANCE:
        for (int j = 0; j < 3; ++j) e.r[j] = R.row(I[1 + j]);
        e.un[0].build({e.r[1], e.r[2]});
        break;
      case GK_BILINEAR: {
        for (int j = 0; j < 3; ++j) e.r[j] = R.row(I[1 + j]);
        e.has_a = I[4] != 0;
        e.state_bits = 1;
        Slot s;
        s.u = e.r[0];
        s.w = e.r[0];
        s.k = D[0];
        s.c = 0.0;
        e.slot[0] = (int32_t)R.slots.size();
        R.slots.push_back(s);
        break;
      }
      case GK_QUADLOSS:
        e.r[0] = R.row(I[1]);
        break;
      case GK_MOTOR:
      case GK_MOTOR_REACTION:
        e.r[0] = R.row(I[1]);
        if (e.kind == GK_MOTOR_REACTION) e.r[1] = R.row(I[6]);
        e.motor.law = I[2];
        e.motor.speeds = sp.dpool + I[3];
        e.motor.torques = sp.dpool + I[3] + I[4];
        e.motor.n = I[4];
        e.motor.pulsating = I[5] != 0;
        e.motor.T_s = D[0];
        e.motor.omega_0 = D[1];
        e.motor.f_mains = D[2];
        e.motor.t_on = D[3];
        if (e.motor.law == 1 && e.motor.n < 1) {
          err = "motor table without entries";
          return false;
        }
        break;
      case GK_GYRO:
        e.g_ptr = sp.ipool + I[1];
        e.g_col = sp.ipool + I[2];
        e.g_val = sp.dpool + I[3];
        e.speed = sp.ipool + I[4];
        e.n_speed = I[5];
        if (sp.exact) e.g_dense = sp.dpool + I[6];
        if (e.n_speed < 1) { err = "gyroscopic element without speed DOFs"; return false; }
        break;
      case GK_GEAR: {
        for (int j = 0; j < 7; ++j) e.r[j] = R.row(I[1 + j]);
        PitchError *pe[2] = {&e.ep, &e.eg};
        for (int m = 0; m < 2; ++m) {
          pe[m]->kind = I[8 + 3 * m];
          pe[m]->table = sp.dpool + I[9 + 3 * m];
          pe[m]->n = I[10 + 3 * m];
          pe[m]->e = D[4 + 2 * m];
          pe[m]->phase = D[5 + 2 * m];
        }
        for (int i = 0; i < 2; ++i) {
          e.un[i].build({e.r[i], e.r[5], e.r[6], e.r[2 + i]});
          max_union = std::max(max_union, e.un[i].idx.size());
          Slot s;
          s.u = e.r[2 + i];      // force row
          s.w = e.r[i];          // penetration row
          s.k = D[0];
          s.c = D[1];
          e.slot[i] = (int32_t)R.slots.size();
          R.slots.push_back(s);
        }
        e.state_bits = 2;
        break;
      }
      default:
        err = "unknown nonlinear element kind " + std::to_string(e.kind);
        return false;
    }
    e.state_off = R.n_state_bits;
    R.n_state_bits += e.state_bits;
  }
  R.sig.resize(sp.n_sig_ops);
  int cols = 0;
  for (int32_t k = 0; k < sp.n_sig_ops; ++k) {
    SigOp &op = R.sig[k];
    std::memcpy(op.i, sp.sig_i + (size_t)k * GK_NI, sizeof(op.i));
    std::memcpy(op.d, sp.sig_d + (size_t)k * GK_ND, sizeof(op.d));
    op.kind = op.i[0];
    switch (op.kind) {
      case GK_SIG_TIME: case GK_SIG_ITER: case GK_SIG_MEAN_V: case GK_SIG_ROW: cols += 1; break;
      case GK_SIG_BEARING: cols += 4; break;
      case GK_SIG_ELEMENT: {
        if (op.i[1] < 0 || op.i[1] >= sp.n_nl) {
          err = "signal of an unknown element";
          return false;
        }
        int kind = R.nl[op.i[1]].kind;
        cols += kind == GK_GEAR ? 8 : (kind == GK_BILINEAR ? 4 : 1);
        break;
      }
      default: err = "unknown signal kind"; return false;
    }
    if (op.kind == GK_SIG_ROW) op.r[0] = R.row(op.i[1]);
    if (op.kind == GK_SIG_BEARING)
      for (int j = 0; j < 3; ++j) op.r[j] = R.row(op.i[1 + j]);
  }
  if (cols != sp.n_signals) {
    err = "signal columns: the spec says " + std::to_string(sp.n_signals) + ", the ops give " +
          std::to_string(cols);
    return false;
  }
  R.use_woodbury = sp.solver == 1 && !sp.exact;
  if (sp.exact && !(sp.dense_m && sp.dense_c && sp.dense_k && sp.dense_am && sp.dense_ac &&
                    sp.dense_ak && sp.dense_rows)) {
    err = "exact mode without the dense matrices and rows";
    return false;
  }
  if (R.use_woodbury) {
    R.B.n = n; R.B.ptr = sp.b_ptr; R.B.col = sp.b_col;
    R.base_pattern.pattern(n, sp.b_ptr, sp.b_col);
  }
  for (Vec *v : {&R.delta, &R.corr, &R.q1, &R.v1, &R.a1, &R.fc, &R.fn, &R.r, &R.ro, &R.scale,
                 &R.acc, &R.qs, &R.absv, &R.tmp, &R.Cv_it, &R.Kq_it, &R.Ma_it, &R.dense_tmp})
    v->assign(n, 0.0);
  R.tmp2.assign(std::max<size_t>(n, max_union), 0.0);
  R.sample_row.assign(sp.n_signals, 0.0);
  R.bits.assign(R.n_state_bits, 0);
  R.g_res.assign(sp.n_groups, 0.0);
  R.g_scale.assign(sp.n_groups, 0.0);
  R.g_corr.assign(sp.n_groups, 0.0);
  R.g_delta.assign(sp.n_groups, 0.0);
  R.floors.assign(sp.n_groups, 0.0);
  for (int i = 0; i < n; ++i)
    if (sp.group[i] < 0 || sp.group[i] >= sp.n_groups) { err = "bad DOF group"; return false; }
  R.MCK.build(n, sp.m_ptr, sp.m_col, sp.m_val, sp.rs_ptr, sp.rs_col, sp.rsc_val, sp.rsk_val);
  R.group_rows.assign(sp.n_groups, {});
  for (int i = 0; i < n; ++i) R.group_rows[sp.group[i]].push_back(i);
  R.cur.resize(n);
  R.cur.t = sp.t0;
  std::memcpy(R.cur.q.data(), sp.q0, sizeof(double) * n);
  std::memcpy(R.cur.v.data(), sp.v0, sizeof(double) * n);
  std::memcpy(R.cur.a.data(), sp.a0, sizeof(double) * n);
  std::memcpy(R.cur.fn.data(), sp.fn0, sizeof(double) * n);
  R.linear_terms(R.cur.a.data(), R.cur.v.data(), R.cur.q.data(), R.tmp.data(),
                 R.cur.Cv.data(), R.cur.Kq.data());
  R.pool.resize(sp.max_halvings + 2);
  for (State &s : R.pool) s.resize(n);
  R.total_steps = sp.n_steps + (sp.last_h > 0.0 ? 1 : 0);
  return true;
}

}  // namespace

extern "C" {

#ifndef GEARS_SOURCE_HASH
#define GEARS_SOURCE_HASH ""
#endif

int32_t gk_abi_version(void) { return GK_ABI_VERSION; }
const char *gk_source_hash(void) { return GEARS_SOURCE_HASH; }
int32_t gk_spec_size(void) { return (int32_t)sizeof(gk_spec); }
int32_t gk_status_size(void) { return (int32_t)sizeof(gk_status); }

void *gk_create(const gk_spec *spec, char *err, int32_t errlen) {
  std::string why;
  if (spec == nullptr || spec->abi_version != GK_ABI_VERSION) {
    why = "ABI version mismatch";
  } else {
    try {
      auto R = std::make_unique<Run>();
      if (build(*R, spec, why)) return R.release();
    } catch (const std::exception &exc) {
      why = exc.what();
    }
  }
  if (err && errlen > 0) std::snprintf(err, errlen, "%s", why.c_str());
  return nullptr;
}

int32_t gk_run(void *run, double wall_budget_s, gk_status *status) {
  Run *R = static_cast<Run *>(run);
  int32_t s;
  try {
    s = R->run(wall_budget_s);
  } catch (const std::exception &) {
    R->st.state = s = 3;
  }
  if (status) *status = R->st;
  return s;
}

void gk_destroy(void *run) { delete static_cast<Run *>(run); }

}  // extern "C"
