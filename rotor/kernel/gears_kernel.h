/* GEARS native time-stepping kernel: the C ABI that rotor/native binds with ctypes.
 *
 * The Python side serialises a built RotorModel into the plain arrays and records of a
 * gk_spec (rotor/native/plan.py fills it; gk_records.h describes the records), allocates
 * the output buffers, and calls gk_run repeatedly (each call advances until a wall-time
 * budget is spent, so that Python can report progress); the kernel runs the whole time
 * loop (Newmark, Newmark with located switches, generalized-alpha or Bathe) in between,
 * with no call back into Python.
 *
 * Units: SI throughout, as in the Python engine (time [s], the model's DOFs).
 */
#ifndef GEARS_KERNEL_H
#define GEARS_KERNEL_H

#include <stdint.h>

#include "gk_records.h"

#ifdef __cplusplus
extern "C" {
#endif

#define GK_ABI_VERSION 14

/* gk_spec.scheme: the time-integration scheme (rotor.integrators.SCHEMES' names) */
enum gk_scheme {
  GK_SCHEME_NEWMARK = 0,             /* "newmark": beta, gamma */
  GK_SCHEME_GENERALIZED_ALPHA = 1,   /* "generalized-alpha": rho_inf */
  GK_SCHEME_BATHE = 2,               /* "bathe": trapezoidal half step, then 3-point BDF */
  GK_SCHEME_NEWMARK_EVENTS = 3       /* "newmark-events": Newmark (beta, gamma) with every
                                        switch located inside the step (event_*) */
};

/* gk_status.why_substep: the sub-step of a scheme that failed */
enum gk_substep {
  GK_SUBSTEP_STEP = 0,               /* a one-stage scheme's step */
  GK_SUBSTEP_TRAPEZOIDAL = 1,        /* Bathe's first sub-step */
  GK_SUBSTEP_BACKWARD_EULER = 2,     /* Bathe's second sub-step */
  GK_SUBSTEP_HELD = 3,               /* newmark-events: a sub-step with the states held */
  GK_SUBSTEP_ROTOR = 4               /* a partitioned exchange: the rotor with the seats
                                        held */
};

/* gk_spec.coupling: the rotor-housing exchange (coupling/partitioned.py) */
enum gk_coupling {
  GK_COUPLING_NONE = 0,              /* condensed, or no housing: one system */
  GK_COUPLING_FIXED_POINT = 1,       /* Dirichlet-Neumann exchange, relaxation 1 */
  GK_COUPLING_AITKEN = 2             /* the same with Aitken's dynamic relaxation */
};

/* The library's exported functions (everything else in it is internal). */
#if defined(__GNUC__)
#define GK_API __attribute__((visibility("default")))
#else
#define GK_API
#endif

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

  /* the records (gk_records.h): each a struct gk_<record>, starting with its kind, at an
   * 8-byte aligned byte offset of `records` */
  const uint8_t *records;
  int64_t records_size;          /* [bytes] */
  /* nonlinear elements, in RotorModel.nonlinear's order: the offsets of their records */
  int32_t n_nl;
  const int32_t *nl_at;
  /* recorded signals, in the Recorder's order: the offsets of their operations' records */
  int32_t n_sig_ops;
  const int32_t *sig_at;
  int32_t n_signals;             /* columns written per sample */

  /* scheme (gk_scheme): Newmark's beta and gamma, generalized-alpha's rho_inf in [0, 1];
   * the Newton iteration's tolerance and iterations, the halvings of a failing step */
  int32_t scheme;
  double beta, gamma, rho_inf, rtol;
  int32_t max_iterations, max_halvings;
  double energy_gain_limit;      /* stop when E / (|E0| + positive work) exceeds it */
  /* newmark-events (EventNewmarkStepper's parameters): the switches located per step before
   * the rest of it is one plain step, the points of a held trial at which the switching
   * functions' signs are checked; the shortest piece of a step and the width of a switch
   * instant's final bracket, both relative to the step */
  int32_t event_max, event_samples;
  double event_min_substep, event_xtol;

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

  /* partitioned coupling (gk_coupling; PartitionedStepper, rotor/partition.py): Newmark
   * (beta, gamma) on the rotor's rows (every DOF but the housing's n_h DOFs with mass) with
   * the housing's held, and the housing's own linear Newmark step on those, exchanged until
   * the seat motion converges */
  int32_t coupling;
  int32_t n_housing_dofs;        /* n_h */
  int32_t n_seat_rows;           /* rows of S */
  int32_t max_interface_iterations;
  double interface_rtol, aitken_initial;
  /* row-major: the housing's own M, C, K on its DOFs with mass (n_h x n_h); what the
   * rotor's side puts on the housing's rows of K and C (n_h x n); the seats' rows S
   * (n_seat_rows x n_h) */
  const double *hb_m, *hb_c, *hb_k;
  const double *h_kx, *h_cx;
  const double *seat_s;
  const int32_t *housing_dofs;   /* the n_h DOFs, ascending */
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
  int32_t why_kind;              /* 1 non-finite unbalanced force, 2 no convergence, 3 a
                                    non-finite Newton iterate, 4 no regime at a switching
                                    surface, 5 the rotor-housing interface did not converge */
  int32_t fail_depth;
  int32_t dense_fallbacks;       /* factorizations of solver 1 that fell back to dense */
  int32_t why_substep;           /* gk_substep: where the innermost failure was */
  double fail_t;                 /* kind 1: start of the failing sub-step; kind 2: t1 */
  double fail_dt;                /* the failing sub-step's dt */
  double why_t1, why_dt;         /* the innermost failure's t1 and dt */
  double why_load, why_hi;       /* why_kind 4: the load a switching surface needed and
                                    its bound [N] */
  double fail_E, fail_gain;      /* kind 4: the energy [J] and its ratio to the budget */
  double wall_s;                 /* time spent in gk_run so far [s] */
  /* newmark-events: its statistics over the run (EventNewmarkStepper.stats): switches
   * located, held sub-steps spent locating them, the most located in one step, steps whose
   * rest was one plain step at event_max, switches stepped to at the shortest piece,
   * interior sign changes the held sub-step did not confirm, pieces redone as plain steps */
  int64_t events, event_location_substeps, event_max_per_step, event_limit_reached,
      event_min_substep_clamps, event_unconfirmed, event_plain_pieces;
  /* partitioned coupling: exchanges over the accepted (sub-)steps, those steps, the most
   * in one; why_kind 5: the exchanges made and the seat-motion residual's first and last
   * sizes [m] */
  int64_t interface_exchanges, interface_steps;
  int32_t interface_max, why_exchanges;
  double why_first_m, why_last_m;
} gk_status;

GK_API int32_t gk_abi_version(void);
/* sha1 of the sources the library was built from (see CMakeLists.txt), or "" */
GK_API const char *gk_source_hash(void);
GK_API int32_t gk_spec_size(void);
GK_API int32_t gk_status_size(void);

/* One field of one record (gk_records.h), as this library was compiled. */
typedef struct gk_field_info {
  const char *record;            /* the record's name: "gear" for struct gk_gear */
  const char *family;            /* "element" or "signal" */
  int32_t code;                  /* the record's kind code */
  int32_t record_size;           /* sizeof(struct gk_<record>) [bytes] */
  const char *field;             /* the field's name ("kind" first) */
  const char *type;              /* "int32_t" or "double" */
  int32_t offset;                /* offsetof [bytes] */
  int32_t size;                  /* sizeof the field [bytes] */
} gk_field_info;

/* The records' description: *fields points at one entry per field of every record, the
 * records in table order and their fields in struct order. Returns the entry count. */
GK_API int32_t gk_record_fields(const gk_field_info **fields);

/* One of the codes the records carry (GK_CONSTANTS of gk_records.h). */
typedef struct gk_constant_info {
  const char *name;              /* "PITCH_PAPER" for GK_PITCH_PAPER */
  int32_t value;
} gk_constant_info;

/* The codes: *constants points at one entry each. Returns their count. */
GK_API int32_t gk_constants(const gk_constant_info **constants);

/* Build a run from the spec (the spec's arrays must outlive the run). Returns NULL and a
 * message in err on failure. */
GK_API void *gk_create(const gk_spec *spec, char *err, int32_t errlen);

/* Advance until done, failed, or wall_budget_s [s] of wall time is spent (<= 0: no
 * budget). Fills *status; returns status->state. */
GK_API int32_t gk_run(void *run, double wall_budget_s, gk_status *status);

GK_API void gk_destroy(void *run);

#ifdef __cplusplus
}
#endif

#endif
