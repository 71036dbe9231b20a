// GEARS kernel: numpy's own arithmetic (the exact mode's BLAS calls, np.mean's pairwise sum,
// Python's float modulo, np.interp), the BLAS/LAPACK entry points, and the refusal a
// build throws (see run.h).
#ifndef GEARS_KERNEL_NUMERIC_H
#define GEARS_KERNEL_NUMERIC_H

#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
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

namespace gk {

constexpr double TWO_PI = 2.0 * M_PI;
constexpr double EPS = 2.220446049250313e-16;

using Vec = std::vector<double>;

// A spec the kernel cannot run (gk_create reports its message).
struct Refusal : std::runtime_error {
  explicit Refusal(const std::string &why) : std::runtime_error(why) {}
};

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
inline double np_pairwise_sum(const double *a, int64_t n) {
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

inline double now_s() {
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

// np.interp(x, xp, fp) for increasing xp, held constant beyond the ends.
inline double np_interp(double x, const double *xp, const double *fp, int32_t n) {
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

}  // namespace gk

#endif
