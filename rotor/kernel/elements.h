// GEARS kernel: the nonlinear elements' data and the signal operations (see run.h).
#ifndef GEARS_KERNEL_ELEMENTS_H
#define GEARS_KERNEL_ELEMENTS_H

#include <cstdint>

#include "gears_kernel.h"
#include "linalg.h"

namespace gk {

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
  double d[8] = {0};        // parameters, as build() sets them from the record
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
  int32_t i[5] = {0};
  double d[8] = {0};        // parameters, as build() sets them from the record
  Row r[3];
};

}  // namespace gk

#endif
