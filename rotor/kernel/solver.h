// GEARS kernel: the linear solver of the Newton iteration (solver.cpp), one factorization
// of K_eff per (scheme's tag, dt, discrete state), kept in a cache as the Python Newton
// core keeps its LU factors (rotor/integrators/newton.py NewtonCore.factor).
//
// Solver 0 factors the whole K_eff (dense LAPACK dgetrf). Solver 1 factors a base matrix
// once per dt (the rotor's banded part and the housing's diagonal, an envelope LU without
// pivoting, linalg.h) and treats every bearing-to-housing coupling and every active contact
// or knee as a rank-one term (Sherman-Morrison-Woodbury): a new discrete state costs a
// small capacitance matrix. Every solver-1 factorization is checked against K_eff on a
// test vector and falls back to the dense factorization if it is not accurate to
// round-off (docs/numerics.md).
#ifndef GEARS_KERNEL_SOLVER_H
#define GEARS_KERNEL_SOLVER_H

#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "linalg.h"

namespace gk {

class Model;

// K_eff = cK K + cC C + cM M, plus (k cK + c cC) u w^T for each active rank-one term: the
// coefficients a scheme gives for a (sub-)step of dt (Newmark: 1, gamma / (beta dt),
// 1 / (beta dt^2); step.h has the others).
struct Coefficients {
  double cK = 1.0, cC = 0.0, cM = 0.0;
};

// Which K_eff family a (sub-)step factors (newton.py Equations.tag): each keeps its own
// factors and is cleared on its own, as the Python core's per-tag caches; Bathe's two
// sub-steps have two K_eff for one step length. TAG_ROTOR is Newmark's K_eff on the rotor's
// rows and columns only (a partitioned exchange's rotor step, the housing's rows held:
// Equations.rows, K_eff[R, R]).
enum FactorTag { TAG_NEWMARK = 0, TAG_ALPHA = 1, TAG_BDF = 2, TAG_ROTOR = 3, N_TAGS = 4 };

// Solver 1, per dt: the base factorization and A^-1 u of every candidate rank-one column.
struct DtContext {
  double dt = 0.0;
  Coefficients co;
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

// One factorization of K_eff, or of K_eff[R, R] on the rotor's rows R (TAG_ROTOR).
struct Factor {
  bool dense = true;
  bool restricted = false;   // K_eff[R, R]: solves for R, zero elsewhere
  // dense
  Vec lu;                    // column-major n x n
  std::vector<int> ipiv;
  // Woodbury
  DtContext *ctx = nullptr;
  std::vector<int32_t> cols; // active candidate columns
  SmallLU cap;
  std::vector<Vec> Q;        // Z_J Cap^-1, by columns
};

class LinearSolver {
 public:
  void build(const Model &model, const gk_spec &sp);
  // The factorization of K_eff for a (sub-)step of dt of the scheme's family `tag`, with
  // coefficients `co`, in the discrete state `bits` (from the cache, or made and cached).
  const Factor &factor(FactorTag tag, double dt, const Coefficients &co,
                       const std::vector<uint8_t> &bits);
  // x = K_eff^-1 x; a factor of K_eff[R, R] solves x[R] = K_eff[R, R]^-1 x[R] and sets the
  // other rows to 0 (NewtonCore._correct with Equations.rows).
  void solve(const Factor &f, double *x) const;
  // the rotor's rows of a partitioned exchange: 1 on R (every row without an exchange)
  const std::vector<uint8_t> &rotor_rows() const { return rotor_row_; }
  // Forget the factorization of (tag, dt, bits), if cached (NewtonCore.solve with
  // keep_factor False: a one-off step length's factors are not kept), and solver 1's base
  // of that dt once no factor uses it.
  void drop(FactorTag tag, double dt, const std::vector<uint8_t> &bits);

  int64_t factorizations = 0;
  int32_t dense_fallbacks = 0;      // factorizations of solver 1 that fell back to dense

 private:
  void dense_factor(Factor &f, const Coefficients &co, const std::vector<uint8_t> &bits);
  void solve_rows(const Factor &f, double *x) const;
  // One tag's factors and solver-1 bases, cleared together when it holds more than
  // cache_limit factors.
  struct Cache {
    std::unordered_map<std::string, std::unique_ptr<Factor>> factors;
    std::vector<std::unique_ptr<DtContext>> contexts;
  };
  static std::string key_of(double dt, const std::vector<uint8_t> &bits);
  DtContext *context(Cache &cache, double dt, const Coefficients &co, bool restricted);
  bool woodbury_factor(Factor &f, Cache &cache, double dt, const Coefficients &co,
                       const std::vector<uint8_t> &bits);
  bool verify(const Factor &f, const Coefficients &co, const std::vector<uint8_t> &bits) const;

  const Model *model_ = nullptr;
  const gk_spec *sp_ = nullptr;
  int n_ = 0;
  std::vector<uint8_t> rotor_row_;  // TAG_ROTOR's rows R: 1 on R (all without exchange)
  std::vector<int32_t> rotor_idx_;  // R, ascending
  mutable Vec gather_;              // x[R] for the dense K_eff[R, R]
  bool use_woodbury_ = false;
  Csr B_;                           // solver 1's base pattern
  Envelope base_pattern_;
  Cache caches_[N_TAGS];
  int last_tag_ = -1;
  std::string last_key_;
  const Factor *last_factor_ = nullptr;
};

}  // namespace gk

#endif
