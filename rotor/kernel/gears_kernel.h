/* GEARS native time-stepping kernel: the C ABI that rotor/native.py binds with ctypes.
 *
 * The Python side serialises a built RotorModel into the plain arrays of a gk_spec
 * (rotor/native.py documents every field's meaning), allocates the output buffers, and
 * calls gk_run repeatedly (each call advances until a wall-time budget is spent, so that
 * Python can report progress); the kernel runs the whole Newmark time loop in between,
 * with no call back into Python.
 *
 * Units: SI throughout, as in the Python engine (time [s], the model's DOFs).
 */
#ifndef GEARS_KERNEL_H
#define GEARS_KERNEL_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define GK_ABI_VERSION 6

/* Each nonlinear element and each signal operation is a fixed-size record of GK_NI ints
 * and GK_ND doubles; variable-length data (tables, index lists, matrices) live in the
 * int/double pools and are referred to by offset and length. */
#define GK_NI 24
#define GK_ND 16

/* nonlinear element kinds (evaluated in the order given, as RotorModel.nonlinear) */
enum {
  GK_UNBALANCE = 1,
  GK_BILINEAR = 2,
  GK_QUADLOSS = 3,
  GK_MOTOR = 4,
  GK_MOTOR_REACTION = 5,
  GK_GYRO = 6,
  GK_GEAR = 7
};

/* signal operations (one or more recorded columns each, in the Recorder's order) */
enum {
  GK_SIG_TIME = 1,       /* time_s */
  GK_SIG_MEAN_V = 2,     /* mean of v over an index list (shaft speeds) */
  GK_SIG_ELEMENT = 3,    /* the signals of nonlinear element i[1] */
  GK_SIG_BEARING = 4,    /* a linear bearing's four signals */
  GK_SIG_ROW = 5,        /* row i[1] @ (q, v or a: i[2] = 0, 1, 2) */
  GK_SIG_ITER = 6        /* iterations of the step */
};

typedef struct gk_spec {
  int32_t abi_version;
  int32_t n;                     /* DOFs */

  /* M in CSR (values and the pattern) */
  const int32_t *m_ptr, *m_col;
  const double *m_val;
  /* C and K on one CSR pattern (the union of theirs) */
  const int32_t *ck_ptr, *ck_col;
  const double *c_val, *k_val;

  /* C and K for the residual: the whole matrices (solver 0), or the base without the
   * housed bearings (solver 1; their rank-one terms are the permanent terms below) */
  const int32_t *rs_ptr, *rs_col;
  const double *rsc_val, *rsk_val;

  /* convergence groups: group index of every DOF, 0..n_groups-1 */
  int32_t n_groups;
  const int32_t *group;

  /* sparse rows: row r has entries row_ptr[r] .. row_ptr[r+1]-1 */
  int32_t n_rows;
  const int32_t *row_ptr, *row_idx;
  const double *row_val;

  /* pools */
  const int32_t *ipool;
  const double *dpool;

  /* nonlinear elements */
  int32_t n_nl;
  const int32_t *nl_i;           /* n_nl * GK_NI */
  const double *nl_d;            /* n_nl * GK_ND */

  /* recorded signals */
  int32_t n_sig_ops;
  const int32_t *sig_i;          /* n_sig_ops * GK_NI */
  const double *sig_d;           /* n_sig_ops * GK_ND */
  int32_t n_signals;             /* columns written per sample */

  /* scheme: Newmark */
  double beta, gamma, rtol;
  int32_t max_iterations, max_halvings;
  double energy_gain_limit;      /* stop when E / (|E0| + positive work) exceeds it */

  /* time grid: n_steps steps of dt from t0, then one of last_h if last_h > 0 */
  double t0, dt, t_end, last_h;
  int64_t n_steps;

  /* initial state (consistent acceleration and its f_n, from Python) */
  const double *q0, *v0, *a0, *fn0;

  /* recording */
  double sample_interval, state_interval;
  int64_t sig_cap, state_cap;
  double *sig_out;               /* n_signals * sig_cap: signal j's samples at j * sig_cap */
  double *state_t_out;           /* state_cap */
  double *state_q_out;           /* state_cap * n */

  /* linear solver: 0 dense LU (LAPACK) of the whole K_eff per state; 1 envelope LU of a
   * base matrix plus the low-rank terms by Sherman-Morrison-Woodbury */
  int32_t solver;
  /* base of solver 1: K_b, C_b, M_b on one CSR pattern, in the order b_perm (row k of the
   * base is DOF b_perm[k]: a bandwidth-reducing order) */
  const int32_t *b_perm;
  const int32_t *b_ptr, *b_col;
  const double *bk_val, *bc_val, *bm_val;
  /* permanent rank-one terms of solver 1: (u row, w row) ints, (k, c) doubles each */
  int32_t n_perm;
  const int32_t *perm_i;         /* n_perm * 2 */
  const double *perm_d;          /* n_perm * 2 */
  /* factor-cache policy (as the Python stepper's): cleared when it holds more than this */
  int32_t cache_limit;

  /* exact mode: numpy's arithmetic (BLAS ddot/dgemv on the dense arrays, dense LU), so that
   * the run is bit for bit the Python engine's on the same machine and BLAS; solver 0 */
  int32_t exact;
  const double *dense_m, *dense_c, *dense_k;      /* n x n, row-major */
  const double *dense_am, *dense_ac, *dense_ak;   /* their absolute values */
  const double *dense_rows;                       /* n_rows x n: every sparse row, whole */
} gk_spec;

typedef struct gk_status {
  int32_t state;                 /* 0 running (budget spent), 1 done, 2 failed */
  int32_t max_iterations;        /* largest iterations of a step */
  int64_t steps;                 /* nominal steps accepted */
  int64_t n_samples, n_states;   /* rows written to sig_out, state_*_out */
  double t;                      /* time of the last accepted state [s] */
  int64_t iterations, halvings, factorizations;
  double energy_residual_J, energy_residual_max_J, energy_scale_J;
  /* failure: kind 1, a step did not converge even after the halvings; kind 2, a
   * non-finite state after a step; kind 3, a non-finite energy; kind 4, an energy above
   * energy_gain_limit times its budget (numerically unstable) */
  int32_t fail_kind;
  int32_t why_kind;              /* 1 non-finite unbalanced force, 2 no convergence */
  int32_t fail_depth;
  int32_t dense_fallbacks;       /* factorizations of solver 1 that fell back to dense */
  double fail_t;                 /* kind 1: start of the failing sub-step; kind 2: t1 */
  double fail_dt;                /* the failing sub-step's dt */
  double why_t1, why_dt;         /* the innermost failure's t1 and dt */
  double fail_E, fail_gain;      /* kind 4: the energy [J] and its ratio to the budget */
  double wall_s;                 /* time spent in gk_run so far [s] */
} gk_status;

int32_t gk_abi_version(void);
/* sha1 of the sources the library was built from (see CMakeLists.txt), or "" */
const char *gk_source_hash(void);
int32_t gk_spec_size(void);
int32_t gk_status_size(void);

/* Build a run from the spec (the spec's arrays must outlive the run). Returns NULL and a
 * message in err on failure. */
void *gk_create(const gk_spec *spec, char *err, int32_t errlen);

/* Advance until done, failed, or wall_budget_s [s] of wall time is spent (<= 0: no
 * budget). Fills *status; returns status->state. */
int32_t gk_run(void *run, double wall_budget_s, gk_status *status);

void gk_destroy(void *run);

#ifdef __cplusplus
}
#endif

#endif
