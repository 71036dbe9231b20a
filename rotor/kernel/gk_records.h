/* GEARS kernel: the records of the nonlinear elements and of the signal operations, the
 * one table of the Python-C++ contract.
 *
 * Each nonlinear element of a RotorModel and each signal operation of the recorder is one
 * record: a C struct gk_<record> with named fields, generated below from the X-macro
 * tables of this file. rotor/native/records.py mirrors every record field by field (name,
 * type, order) and checks its mirror against gk_record_fields() (abi.cpp) when it loads
 * the library, so that a field added, dropped or moved on one side only is refused there
 * with a "rebuild" message instead of being read in the wrong place.
 *
 * A record is R(code, NAME, name, FIELDS): its kind code (the enum GK_<NAME>), its name
 * (struct gk_<name>) and its fields, F(type, name) each. Every record starts with an
 * int32_t `kind` (its code), added by the generator. Field types are int32_t (a row index
 * into the spec's sparse rows, an offset into the spec's int pool `ipool` or double pool
 * `dpool`, a count, a code) and double (a parameter in SI units). Variable-length data
 * (tables, index lists, matrices) live in the pools.
 *
 * To add an element kind: its fields and record here, its law in elements.cpp (with its
 * build from the record), its mirror in rotor/native/records.py, and its
 * ``kernel_record`` method on the Python element class.
 */
#ifndef GEARS_KERNEL_RECORDS_H
#define GEARS_KERNEL_RECORDS_H

#include <stdint.h>

/* ------------------------------------------------------------- shared groups of fields */

/* A bearing's law (rotor/elements.py Bearing): axial f = k1 e for |e| <= a, beyond it
 * sign(e) (k1 a + k2 (|e| - a)) (paper Eq. 14); radial k_r e, dampers c_a, c_r. */
#define GK_BEARING_LAW_FIELDS(F) \
  F(int32_t, has_knee) /* 1: the axial law has its knee at a; 0: linear, k1 e */ \
  F(double, k1)        /* axial stiffness inside the knee [N/m] */ \
  F(double, k2)        /* axial stiffness beyond the knee [N/m] */ \
  F(double, a)         /* the knee [m] (0 when there is none) */ \
  F(double, c_a)       /* axial damping [N s/m] */ \
  F(double, k_r)       /* radial stiffness, both lateral directions [N/m] */ \
  F(double, c_r)       /* radial damping [N s/m] */

/* A motor's torque T_m = T0(omega) (1 - cos(4 pi f_mains (t - t_on))) after t_on
 * (paper Eq. 1; rotor/elements.py Motor). */
#define GK_MOTOR_LAW_FIELDS(F) \
  F(int32_t, law)       /* GK_MOTOR_LINEAR: T0 = T_s (1 - omega / omega_0); GK_MOTOR_TABLE */ \
  F(int32_t, table)     /* GK_MOTOR_TABLE: dpool offset of n_table speeds [rad/s], then */ \
                        /* n_table torques [N m] (np.interp, held beyond the ends) */ \
  F(int32_t, n_table)   /* entries of the table */ \
  F(int32_t, pulsating) /* 1: the (1 - cos) pulsation; 0: T_m = T0 */ \
  F(double, T_s)        /* stall torque [N m] (GK_MOTOR_LINEAR) */ \
  F(double, omega_0)    /* no-load speed [rad/s] (GK_MOTOR_LINEAR) */ \
  F(double, f_mains)    /* mains frequency [Hz] */ \
  F(double, t_on)       /* switch-on time [s] */

/* One member's cumulative pitch error E(theta) (rotor/gear.py PitchError). */
#define GK_PITCH_ERROR_FIELDS(F, member) \
  F(int32_t, member##_error_kind)  /* GK_PITCH_NONE, _PAPER, _SINUSOID or _TABLE */ \
  F(int32_t, member##_error_table) /* GK_PITCH_TABLE: dpool offset of one value per tooth [m] */ \
  F(int32_t, member##_error_n)     /* GK_PITCH_TABLE: teeth in the table */ \
  F(double, member##_error_e)      /* amplitude e [m] (paper, sinusoid) */ \
  F(double, member##_error_phase)  /* phase [rad] (sinusoid) */

/* A periodic function of a mesh's phase phi in [0, 1) (rotor/mesh.py MeshFunction): the
 * mesh stiffness [N/m] or the static transmission error [m]. */
#define GK_MESH_FUNCTION_FIELDS(F, f) \
  F(int32_t, f##_kind)      /* GK_MESH_CONSTANT (does not vary), _CONTACT_RATIO, _TABLE, */ \
                            /* _HARMONICS */ \
  F(int32_t, f##_table)     /* dpool offset: _TABLE's n values over one cycle; _HARMONICS' */ \
                            /* n triples (order, amplitude, phase [rad]) */ \
  F(int32_t, f##_n)         /* table values, or harmonics */ \
  F(double, f##_mean)       /* _HARMONICS: the mean */ \
  F(double, f##_single)     /* _CONTACT_RATIO: one pair's value */ \
  F(double, f##_double)     /* two pairs' value */ \
  F(double, f##_ratio)      /* transverse contact ratio eps_a */ \
  F(double, f##_overlap)    /* overlap ratio eps_b (0: spur) */ \
  F(double, f##_smoothing)  /* ramp width [cycles] (spur) */

/* -------------------------------------------------------------------- the elements */

/* Disk unbalance (rotor/elements.py _Unbalance): f_n += m e omega^2 (cos(theta) w2 +
 * sin(theta) w3), theta = w_theta . q + phase, omega = w_theta . v. */
#define GK_UNBALANCE_FIELDS(F) \
  F(int32_t, w_theta) /* row: the disk station's torsion angle [rad] */ \
  F(int32_t, w2)      /* row: its displacement along the shaft frame's 2nd axis [m] */ \
  F(int32_t, w3)      /* row: ... along the 3rd axis [m] */ \
  F(double, me)       /* unbalance m e [kg m] */ \
  F(double, phase)    /* its angle at theta = 0 [rad] */

/* A bearing's axial law beyond the knee (rotor/elements.py _BilinearAxial): f_c -=
 * sign(e) dk (|e| - knee) wa for |e| > knee, e = wa . q; one discrete-state bit (the
 * branch) and one tangent slot (dk wa wa^T). Its signals are the bearing's four. */
#define GK_BILINEAR_FIELDS(F) \
  F(int32_t, wa)     /* row: axial relative displacement e, shaft minus seat [m] */ \
  F(int32_t, w2)     /* row: lateral relative displacement, 2nd axis [m] */ \
  F(int32_t, w3)     /* row: ... 3rd axis [m] */ \
  F(double, dk)      /* k2 - k1 [N/m] */ \
  F(double, knee)    /* a [m] */ \
  GK_BEARING_LAW_FIELDS(F)

/* A quadratic (fan) loss (rotor/elements.py _QuadraticLoss): torque -c omega |omega|. */
#define GK_QUADRATIC_LOSS_FIELDS(F) \
  F(int32_t, w)      /* row: the loss station's torsion angle [rad] */ \
  F(double, c)       /* [N m s^2/rad^2] */

/* The motor torque on the armature (rotor/elements.py _MotorTorque): f_n += T_m w. */
#define GK_MOTOR_FIELDS(F) \
  F(int32_t, w)      /* row: the motor station's torsion angle [rad]; omega = w . v */ \
  GK_MOTOR_LAW_FIELDS(F)

/* The motor torque's reaction on the housing (coupling/modal_housing.py MotorReaction):
 * f_n -= T_m u, T_m at omega = w . v. */
#define GK_MOTOR_REACTION_FIELDS(F) \
  F(int32_t, w)      /* row: the motor station's torsion angle [rad] */ \
  F(int32_t, u)      /* row: the stator's rotation per modal coordinate [rad] */ \
  GK_MOTOR_LAW_FIELDS(F)

/* Gyroscopic forces of one shaft (rotor/elements.py Gyroscopic): f_n -= Omega G v,
 * Omega the mean of v over the shaft's torsion DOFs. */
#define GK_GYROSCOPIC_FIELDS(F) \
  F(int32_t, g_ptr)   /* ipool offset of G's CSR row pointers (n + 1) */ \
  F(int32_t, g_col)   /* ipool offset of its column indices */ \
  F(int32_t, g_val)   /* dpool offset of its values [kg m^2] */ \
  F(int32_t, speed)   /* ipool offset of the speed DOFs' indices */ \
  F(int32_t, n_speed) /* how many */ \
  F(int32_t, g_dense) /* exact mode: dpool offset of G, n x n row-major */

/* The gear impact element (rotor/gear.py GearImpact): per flank a penetration
 * d = pen . q +- E - B0 and, while d > 0, the no-pull load f = max(W, 0) along the flank's
 * force row, W = k d + c d' (GK_CONTACT_PAPER) or k d (1 + alpha d')
 * (GK_CONTACT_HUNT_CROSSLEY), k the mesh stiffness at the mesh phase (k_ref, the field k,
 * when it does not vary); E includes the transmission error; two discrete-state bits and
 * two tangent slots (forward, reverse). Its signals are GearImpact.signals's eight, ten
 * with `whine`. */
#define GK_GEAR_FIELDS(F) \
  F(int32_t, pen_forward)   /* row: forward flank's penetration without E and B0 [m] */ \
  F(int32_t, pen_reverse)   /* row: reverse flank's [m] */ \
  F(int32_t, force_forward) /* row: where the forward flank's unit load W_t acts */ \
  F(int32_t, force_reverse) /* row: the reverse flank's */ \
  F(int32_t, w_S)           /* row: S from the torsion angles alone [m] */ \
  F(int32_t, w_theta_p)     /* row: pinion's rotation [rad] */ \
  F(int32_t, w_theta_g)     /* row: gear's rotation [rad] */ \
  F(int32_t, law)           /* GK_CONTACT_PAPER or GK_CONTACT_HUNT_CROSSLEY */ \
  GK_PITCH_ERROR_FIELDS(F, pinion) \
  GK_PITCH_ERROR_FIELDS(F, gear) \
  F(double, k)              /* contact stiffness, or its mean k_ref [N/m] */ \
  F(double, c)              /* contact damping C_g [N s/m] (GK_CONTACT_PAPER) */ \
  F(double, alpha)          /* Hunt-Crossley damping alpha [s/m] (0 for the paper's law) */ \
  F(double, B0)             /* initial backlash [m] */ \
  F(double, sigma_g)        /* +-1: the gear's sense of rotation that meshes */ \
  F(int32_t, teeth_p)       /* pinion teeth: phi = frac(teeth_p theta_p / 2 pi) */ \
  F(int32_t, whine)         /* 1: the mesh stiffness varies or an error excites it: its */ \
                            /* stiffness and DTE are signals too */ \
  GK_MESH_FUNCTION_FIELDS(F, stiffness) \
  GK_MESH_FUNCTION_FIELDS(F, ste)

/* code, NAME (enum GK_<NAME>), name (struct gk_<name>), fields */
#define GK_ELEMENT_RECORDS(R) \
  R(1, UNBALANCE, unbalance, GK_UNBALANCE_FIELDS) \
  R(2, BILINEAR, bilinear, GK_BILINEAR_FIELDS) \
  R(3, QUADLOSS, quadratic_loss, GK_QUADRATIC_LOSS_FIELDS) \
  R(4, MOTOR, motor, GK_MOTOR_FIELDS) \
  R(5, MOTOR_REACTION, motor_reaction, GK_MOTOR_REACTION_FIELDS) \
  R(6, GYRO, gyroscopic, GK_GYROSCOPIC_FIELDS) \
  R(7, GEAR, gear, GK_GEAR_FIELDS)

/* --------------------------------------------------------------- the signal operations */
/* Each writes one or more recorded columns, in the Recorder's order (coupling/run/results.py). */

#define GK_NO_FIELDS(F)

/* time_s */
#define GK_SIG_TIME_FIELDS GK_NO_FIELDS

/* the mean of v over an index list (a shaft's speed [rad/s]) */
#define GK_SIG_MEAN_V_FIELDS(F) \
  F(int32_t, idx)   /* ipool offset of the indices */ \
  F(int32_t, n)     /* how many */

/* the signals of a nonlinear element (as many as its law records) */
#define GK_SIG_ELEMENT_FIELDS(F) \
  F(int32_t, element) /* its index in the spec's elements */

/* a linear bearing's four signals (rotor/elements.py _BearingSignals): the forces on the
 * seat [N], axial, radial 2 and 3, and the axial relative displacement [m] */
#define GK_SIG_BEARING_FIELDS(F) \
  F(int32_t, wa)     /* row: axial relative displacement, shaft minus seat [m] */ \
  F(int32_t, w2)     /* row: lateral, 2nd axis [m] */ \
  F(int32_t, w3)     /* row: lateral, 3rd axis [m] */ \
  GK_BEARING_LAW_FIELDS(F)

/* row . q, v or a (a probe, a housing sensor's acceleration) */
#define GK_SIG_ROW_FIELDS(F) \
  F(int32_t, row)      /* the row */ \
  F(int32_t, quantity) /* GK_DISPLACEMENT, GK_VELOCITY or GK_ACCELERATION */

/* the Newton iterations of the step */
#define GK_SIG_ITERATIONS_FIELDS GK_NO_FIELDS

#define GK_SIGNAL_RECORDS(R) \
  R(1, SIG_TIME, sig_time, GK_SIG_TIME_FIELDS) \
  R(2, SIG_MEAN_V, sig_mean_v, GK_SIG_MEAN_V_FIELDS) \
  R(3, SIG_ELEMENT, sig_element, GK_SIG_ELEMENT_FIELDS) \
  R(4, SIG_BEARING, sig_bearing, GK_SIG_BEARING_FIELDS) \
  R(5, SIG_ROW, sig_row, GK_SIG_ROW_FIELDS) \
  R(6, SIG_ITER, sig_iterations, GK_SIG_ITERATIONS_FIELDS)

/* ------------------------------------------------------------------------ constants */
/* The codes the records' fields carry (exported by gk_constants(), checked as the
 * records are). */
#define GK_CONSTANTS(C) \
  C(PITCH_NONE, 0) C(PITCH_PAPER, 1) C(PITCH_SINUSOID, 2) C(PITCH_TABLE, 3) \
  C(MOTOR_LINEAR, 0) C(MOTOR_TABLE, 1) \
  C(CONTACT_PAPER, 0) C(CONTACT_HUNT_CROSSLEY, 1) \
  C(MESH_CONSTANT, 0) C(MESH_CONTACT_RATIO, 1) C(MESH_TABLE, 2) C(MESH_HARMONICS, 3) \
  C(DISPLACEMENT, 0) C(VELOCITY, 1) C(ACCELERATION, 2)

/* ----------------------------------------------------------------- the generated code */
#define GK_DECLARE_FIELD_(type, name) type name;
#define GK_DECLARE_RECORD_(code, NAME, name, FIELDS) \
  typedef struct gk_##name { int32_t kind; FIELDS(GK_DECLARE_FIELD_) } gk_##name;
GK_ELEMENT_RECORDS(GK_DECLARE_RECORD_)
GK_SIGNAL_RECORDS(GK_DECLARE_RECORD_)

#define GK_DECLARE_KIND_(code, NAME, name, FIELDS) GK_##NAME = code,
enum gk_element_kind { GK_ELEMENT_RECORDS(GK_DECLARE_KIND_) };
enum gk_signal_kind { GK_SIGNAL_RECORDS(GK_DECLARE_KIND_) };

#define GK_DECLARE_CONSTANT_(NAME, value) GK_##NAME = value,
enum gk_constant { GK_CONSTANTS(GK_DECLARE_CONSTANT_) };

#endif
