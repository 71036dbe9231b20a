// GEARS kernel: the elements' force laws, potentials and signals (elements.h), each a
// transcription of its Python class, operation by operation.

#include "elements.h"

#include <algorithm>
#include <cmath>

namespace gk {

int BearingLaw::signals(const Row &wa, const Row &w2, const Row &w3, const double *q,
                        const double *v, double *out) const {
  // bearing_<name>_axial_N, _radial2_N, _radial3_N, _axial_e_m (rotor/elements.py
  // _BearingSignals.signals)
  double ea = wa.dot(q), e2 = w2.dot(q), e3 = w3.dot(q);
  double F;
  if (!has_knee || std::fabs(ea) <= a) F = k1 * ea;
  else F = std::copysign(k1 * a + k2 * (std::fabs(ea) - a), ea);
  out[0] = F + c_a * wa.dot(v);
  out[1] = k_r * e2 + c_r * w2.dot(v);
  out[2] = k_r * e3 + c_r * w3.dot(v);
  out[3] = ea;
  return 4;
}

namespace {

// A member's cumulative pitch error E(theta) [m] and dE/dtheta (rotor/gear.py PitchError).
struct PitchError {
  int kind = GK_PITCH_NONE;
  double e = 0.0, phase = 0.0;     // [m], [rad]
  const double *table = nullptr;   // one value per tooth [m]
  int32_t n = 0;
  void eval(double theta, double &E, double &dE) const {
    if (kind == GK_PITCH_NONE || (kind != GK_PITCH_TABLE && e == 0.0)) {
      E = 0.0; dE = 0.0; return;
    }
    if (kind == GK_PITCH_PAPER) {  // the jump SAWTOOTH_JUMP_GUARD_RAD below each turn
      double x = py_mod(theta, TWO_PI);
      if (x > TWO_PI - 1e-9) x -= TWO_PI;
      E = e * x / TWO_PI; dE = e / TWO_PI; return;
    }
    if (kind == GK_PITCH_SINUSOID) {
      E = e * std::sin(theta + phase); dE = e * std::cos(theta + phase); return;
    }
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

// A periodic function of the mesh phase (rotor/mesh.py MeshFunction), with its
// arithmetic: the value and its slope per mesh cycle at phi in [0, 1).
struct MeshFunction {
  int kind = GK_MESH_CONSTANT;
  const double *table = nullptr;
  int32_t n = 0;
  double mean = 0.0, single = 0.0, dbl = 0.0, ratio = 1.0, overlap = 0.0, smoothing = 0.0;
  // lines_in_contact's _box: [0, width) periodic, averaged over `smoothing` cycles
  static double box(double phi, double width, double smoothing) {
    if (smoothing <= 0.0) return phi < width ? 1.0 : 0.0;
    const double lo = phi - 0.5 * smoothing, hi = phi + 0.5 * smoothing;
    double covered = 0.0;
    for (double j : {-1.0, 0.0, 1.0})
      covered += std::max(0.0, std::min(hi, j + width) - std::max(lo, j));
    return covered / smoothing;
  }
  double lines(double phi) const {       // mesh.py lines_in_contact
    if (overlap <= 0.0) {
      const double whole = std::floor(ratio);
      return whole + box(phi, ratio - whole, smoothing);
    }
    double total = 0.0;
    for (int j = 0; j < ratio + overlap + 1.0; ++j) {
      const double u = phi + (double)j;
      total += std::max(0.0, std::min(u, ratio) - std::max(u - overlap, 0.0));
    }
    return total / overlap;
  }
  void eval(double phi, double &value, double &slope) const {
    slope = 0.0;
    if (kind == GK_MESH_CONSTANT) { value = mean; return; }
    if (kind == GK_MESH_HARMONICS) {
      value = mean;
      for (int32_t h = 0; h < n; ++h) {
        const double order = table[3 * h], amp = table[3 * h + 1], psi = table[3 * h + 2];
        const double arg = TWO_PI * order * phi + psi;
        value += amp * std::cos(arg);
        slope -= amp * TWO_PI * order * std::sin(arg);
      }
      return;
    }
    if (kind == GK_MESH_TABLE) {
      const double x = phi * (double)n;
      const double ix = std::trunc(x);
      const int64_t k = ((int64_t)ix) % n;
      const double c0 = table[k], c1 = table[(k + 1) % n];
      value = c0 + (x - ix) * (c1 - c0);
      slope = (c1 - c0) * (double)n;
      return;
    }
    value = single + (dbl - single) * (lines(phi) - 1.0);
  }
};

// mesh.py mesh_phase: x - floor(x), x = teeth theta / 2 pi
inline double mesh_phase(int32_t teeth, double theta) {
  const double x = (double)teeth * theta / TWO_PI;
  return x - std::floor(x);
}

// The motor torque T_m(t, omega) [N m] (rotor/elements.py Motor.torque).
struct MotorLaw {
  int law = GK_MOTOR_LINEAR;     // T_s (1 - omega / omega_0), or GK_MOTOR_TABLE
  double T_s = 0.0, omega_0 = 1.0, f_mains = 50.0, t_on = 0.0;
  bool pulsating = true;
  const double *speeds = nullptr, *torques = nullptr;
  int32_t n = 0;
  template <class Record>
  MotorLaw(const Record &rec, const gk_spec &sp)     // GK_MOTOR_LAW_FIELDS
      : law(rec.law), T_s(rec.T_s), omega_0(rec.omega_0), f_mains(rec.f_mains),
        t_on(rec.t_on), pulsating(rec.pulsating != 0), speeds(sp.dpool + rec.table),
        torques(sp.dpool + rec.table + rec.n_table), n(rec.n_table) {
    if (law == GK_MOTOR_TABLE && n < 1) throw Refusal("motor table without entries");
  }
  double torque(double t, double omega) const {
    if (t < t_on) return 0.0;
    double T0 = law == GK_MOTOR_LINEAR ? T_s * (1.0 - omega / omega_0)
                                       : np_interp(omega, speeds, torques, n);
    if (!pulsating) return T0;
    return T0 * (1.0 - std::cos(4.0 * M_PI * f_mains * (t - t_on)));
  }
};

// Disk unbalance (_Unbalance): m e omega^2 along the section's current angle.
class Unbalance final : public Element {
 public:
  Unbalance(const gk_unbalance &rec, BuildContext &ctx)
      : w_theta_(ctx.rows.row(rec.w_theta)), me_(rec.me), phase_(rec.phase) {
    lateral_.build({ctx.rows.row(rec.w2), ctx.rows.row(rec.w3)});
  }
  void forces(double t, const double *q, const double *v, double *f_c, double *f_n,
              uint8_t *bits, Workspace &ws) const override {
    double theta = w_theta_.dot(q) + phase_;
    double omega = w_theta_.dot(v);
    double F = me_ * omega * omega;
    double Fc = F * std::cos(theta), Fs = F * std::sin(theta);
    const Union &u = lateral_;
    const double *w2 = u.cols[0].data(), *w3 = u.cols[1].data();
    for (size_t k = 0; k < u.idx.size(); ++k) f_n[u.idx[k]] += Fc * w2[k] + Fs * w3[k];
  }

 private:
  Row w_theta_;
  Union lateral_;            // w2, w3
  double me_, phase_;        // [kg m], [rad]
};

// The axial law beyond a bearing's knee (_BilinearAxial), and the bearing's signals.
class BilinearAxial final : public Element {
 public:
  BilinearAxial(const gk_bilinear &rec, BuildContext &ctx)
      : wa_(ctx.rows.row(rec.wa)), w2_(ctx.rows.row(rec.w2)), w3_(ctx.rows.row(rec.w3)),
        dk_(rec.dk), knee_(rec.knee), law_(BearingLaw::of(rec)) {
    slot_ = ctx.add_slot(wa_, wa_, dk_, 0.0);
    state_bits = 1;
  }
  void forces(double t, const double *q, const double *v, double *f_c, double *f_n,
              uint8_t *bits, Workspace &ws) const override {
    // the branch: +1 beyond the knee on the positive side, -1 on the negative side,
    // 0 inside; the outer branches are distinct states (same tangent)
    double ea = wa_.dot(q);
    int branch = ea - knee_ > 0.0 ? 1 : (-ea - knee_ > 0.0 ? -1 : 0);
    bits[state_off] = (uint8_t)(branch == 0 ? 0 : (branch > 0 ? 1 : 2));
    if (branch) {
      double f = std::copysign(dk_ * (std::fabs(ea) - knee_), ea);
      for (int32_t k = 0; k < wa_.n; ++k) f_c[wa_.idx[k]] -= f * wa_.val[k];
    }
  }
  // _BilinearAxial.evaluate_in: the branch held, an outer line continued past its knee
  // (towards and across the band), the inner branch carrying nothing beyond k1.
  void forces_held(double t, const double *q, const double *v, double *f_c, double *f_n,
                   uint8_t *bits, const int8_t *mode, Workspace &ws) const override {
    if (mode[state_off] < 0) {
      forces(t, q, v, f_c, f_n, bits, ws);
      return;
    }
    bits[state_off] = (uint8_t)mode[state_off];
    const int branch = mode[state_off] == 0 ? 0 : (mode[state_off] == 1 ? 1 : -1);
    if (branch) {
      double f = dk_ * (wa_.dot(q) - (double)branch * knee_);
      for (int32_t k = 0; k < wa_.n; ++k) f_c[wa_.idx[k]] -= f * wa_.val[k];
    }
  }
  // _BilinearAxial.switching: e - a and -e - a, the branch +1, -1 or 0 as the first, the
  // second or neither is positive (the tests forces() makes).
  int n_switching() const override { return 2; }
  void switching(const double *q, const double *v, double *out, Workspace &ws) const override {
    const double ea = wa_.dot(q);
    out[0] = ea - knee_;
    out[1] = -ea - knee_;
  }
  double potential(const double *q) const override {
    double over = std::fabs(wa_.dot(q)) - knee_;
    return over > 0 ? 0.5 * dk_ * over * over : 0.0;
  }
  int n_signals() const override { return 4; }
  int signals(double t, const double *q, const double *v, const double *a, double *out,
              Workspace &ws) const override {
    return law_.signals(wa_, w2_, w3_, q, v, out);
  }
  void active_slots(const uint8_t *bits, std::vector<int32_t> &out) const override {
    if (bits[state_off]) out.push_back(slot_);
  }

 private:
  Row wa_, w2_, w3_;
  double dk_, knee_;         // k2 - k1 [N/m], a [m]
  BearingLaw law_;
  int32_t slot_;
};

// A fan's loss torque -c omega |omega| (_QuadraticLoss).
class QuadraticLoss final : public Element {
 public:
  QuadraticLoss(const gk_quadratic_loss &rec, BuildContext &ctx)
      : w_(ctx.rows.row(rec.w)), c_(rec.c) {}
  void forces(double t, const double *q, const double *v, double *f_c, double *f_n,
              uint8_t *bits, Workspace &ws) const override {
    double omega = w_.dot(v);
    double T = c_ * omega * std::fabs(omega);
    for (int32_t k = 0; k < w_.n; ++k) f_n[w_.idx[k]] -= T * w_.val[k];
  }
  int n_signals() const override { return 1; }
  int signals(double t, const double *q, const double *v, const double *a, double *out,
              Workspace &ws) const override {
    double omega = w_.dot(v);
    out[0] = -c_ * omega * std::fabs(omega);
    return 1;
  }

 private:
  Row w_;
  double c_;                 // [N m s^2/rad^2]
};

// The motor torque on the armature (_MotorTorque).
class MotorTorque final : public Element {
 public:
  MotorTorque(const gk_motor &rec, BuildContext &ctx)
      : w_(ctx.rows.row(rec.w)), motor_(rec, ctx.sp) {}
  void forces(double t, const double *q, const double *v, double *f_c, double *f_n,
              uint8_t *bits, Workspace &ws) const override {
    double T = motor_.torque(t, w_.dot(v));
    for (int32_t k = 0; k < w_.n; ++k) f_n[w_.idx[k]] += T * w_.val[k];
  }
  int n_signals() const override { return 1; }
  int signals(double t, const double *q, const double *v, const double *a, double *out,
              Workspace &ws) const override {
    out[0] = motor_.torque(t, w_.dot(v));
    return 1;
  }

 private:
  Row w_;
  MotorLaw motor_;
};

// The motor torque's reaction on the housing's modal coordinates (MotorReaction).
class MotorReaction final : public Element {
 public:
  MotorReaction(const gk_motor_reaction &rec, BuildContext &ctx)
      : w_(ctx.rows.row(rec.w)), u_(ctx.rows.row(rec.u)), motor_(rec, ctx.sp) {}
  void forces(double t, const double *q, const double *v, double *f_c, double *f_n,
              uint8_t *bits, Workspace &ws) const override {
    double T = motor_.torque(t, w_.dot(v));
    for (int32_t k = 0; k < u_.n; ++k) f_n[u_.idx[k]] -= T * u_.val[k];
  }

 private:
  Row w_, u_;
  MotorLaw motor_;
};

// Gyroscopic forces -Omega G v of one shaft (Gyroscopic).
class Gyroscopic final : public Element {
 public:
  Gyroscopic(const gk_gyroscopic &rec, BuildContext &ctx)
      : g_ptr_(ctx.sp.ipool + rec.g_ptr), g_col_(ctx.sp.ipool + rec.g_col),
        g_val_(ctx.sp.dpool + rec.g_val), speed_(ctx.sp.ipool + rec.speed),
        n_speed_(rec.n_speed), g_dense_(ctx.sp.exact ? ctx.sp.dpool + rec.g_dense : nullptr) {
    if (n_speed_ < 1) throw Refusal("gyroscopic element without speed DOFs");
  }
  void forces(double t, const double *q, const double *v, double *f_c, double *f_n,
              uint8_t *bits, Workspace &ws) const override {
    // omega = v[speed_dofs].mean(); f_n -= omega * (G @ v)
    const int n = ws.n;
    double *vs = ws.tmp.data();
    for (int32_t k = 0; k < n_speed_; ++k) vs[k] = v[speed_[k]];
    double omega = np_pairwise_sum(vs, n_speed_) / (double)n_speed_;
    if (ws.exact) {
      blas_mv(n, g_dense_, v, ws.tmp.data());
      for (int i = 0; i < n; ++i) f_n[i] -= omega * ws.tmp[i];
      return;
    }
    for (int i = 0; i < n; ++i) {
      int32_t p0 = g_ptr_[i], p1 = g_ptr_[i + 1];
      if (p0 == p1) continue;
      double g = 0.0;
      for (int32_t p = p0; p < p1; ++p) g += g_val_[p] * v[g_col_[p]];
      f_n[i] -= omega * g;
    }
  }

 private:
  const int32_t *g_ptr_, *g_col_;
  const double *g_val_;      // G in CSR [kg m^2]
  const int32_t *speed_;     // the shaft's torsion DOFs
  int32_t n_speed_;
  const double *g_dense_;    // exact mode: G, n x n row-major
};

// The gear impact element (GearImpact): per flank (0 forward, 1 reverse) a penetration
// and, while it is positive, the no-pull load along the flank's force row, by the paper's
// law or Hunt-Crossley's.
class GearImpact final : public Element {
 public:
  GearImpact(const gk_gear &rec, BuildContext &ctx);
  void forces(double t, const double *q, const double *v, double *f_c, double *f_n,
              uint8_t *bits, Workspace &ws) const override;
  double potential(const double *q) const override;
  int n_signals() const override { return whine_ ? 10 : 8; }
  int signals(double t, const double *q, const double *v, const double *a, double *out,
              Workspace &ws) const override;
  void active_slots(const uint8_t *bits, std::vector<int32_t> &out) const override {
    for (int i = 0; i < 2; ++i)
      if (bits[state_off + i]) out.push_back(slot_[i]);
  }
  void forces_held(double t, const double *q, const double *v, double *f_c, double *f_n,
                   uint8_t *bits, const int8_t *mode, Workspace &ws) const override;
  bool surface(int i, const double *q, const double *v, double &g, double *w,
               double *n_row, double &hi, Workspace &ws) const override;
  int n_switching() const override { return 2; }
  void switching(const double *q, const double *v, double *out, Workspace &ws) const override;

 private:
  // E = E_p - E_g (+ the transmission error) [m] and its slopes on theta_p and theta_g
  // (GearImpact._errors)
  void errors(const double *q, double &E, double &sp, double &sg) const;
  // k at the mesh position of q (GearImpact.mesh_stiffness) [N/m]
  double stiffness(const double *q) const {
    if (!varies_) return k_;
    double k, dk;
    stiffness_.eval(mesh_phase(teeth_, w_theta_p_.dot(q)), k, dk);
    return k;
  }
  // the conservative spring force at d: k d without a varying stiffness, else k_ref d
  double conservative(double spring, double dpen) const { return varies_ ? k_ * dpen : spring; }
  double penetration(int i, const double *q, double E) const {
    const double sign = i == 0 ? 1.0 : -1.0;
    return pen_[i].dot(q) + sign * E - B0_;
  }
  // flank i in contact (d > 0): its penetration gradient (into ws.grad, on the union of
  // its rows), the spring force k d and the no-pull total max(W, 0) [N]
  void load(int i, double dpen, const double *v, double E_slope_p, double E_slope_g,
            double k, Workspace &ws, double &spring, double &total) const;
  // W, the load before the clamp [N], from k d [N] and d' [m/s] (GearImpact._unclamped)
  double unclamped(double spring, double rate) const {
    return hunt_crossley_ ? spring + spring * (alpha_ * rate) : spring + c_ * rate;
  }
  Row pen_[2], force_[2], w_S_, w_theta_p_, w_theta_g_;
  Union flank_[2];           // columns: 0 penetration, 1 w_theta_p, 2 w_theta_g, 3 force
  PitchError ep_, eg_;
  double k_, c_, B0_, sigma_g_;   // [N/m] (k_ref when it varies), [N s/m], [m], +-1
  bool hunt_crossley_;
  double alpha_;                  // [s/m]
  int32_t slot_[2];
  int32_t teeth_;                 // the pinion's: the mesh phase
  bool varies_, has_ste_, whine_; // a varying stiffness, a transmission error, 10 signals
  MeshFunction stiffness_, ste_;
};

GearImpact::GearImpact(const gk_gear &rec, BuildContext &ctx)
    : w_S_(ctx.rows.row(rec.w_S)), w_theta_p_(ctx.rows.row(rec.w_theta_p)),
      w_theta_g_(ctx.rows.row(rec.w_theta_g)), k_(rec.k), c_(rec.c), B0_(rec.B0),
      sigma_g_(rec.sigma_g), hunt_crossley_(rec.law == GK_CONTACT_HUNT_CROSSLEY),
      alpha_(rec.alpha) {
  if (rec.law != GK_CONTACT_PAPER && rec.law != GK_CONTACT_HUNT_CROSSLEY)
    throw Refusal("unknown contact law " + std::to_string(rec.law));
  pen_[0] = ctx.rows.row(rec.pen_forward);
  pen_[1] = ctx.rows.row(rec.pen_reverse);
  force_[0] = ctx.rows.row(rec.force_forward);
  force_[1] = ctx.rows.row(rec.force_reverse);
  const gk_spec &sp = ctx.sp;
  ep_.kind = rec.pinion_error_kind;
  ep_.table = sp.dpool + rec.pinion_error_table;
  ep_.n = rec.pinion_error_n;
  ep_.e = rec.pinion_error_e;
  ep_.phase = rec.pinion_error_phase;
  eg_.kind = rec.gear_error_kind;
  eg_.table = sp.dpool + rec.gear_error_table;
  eg_.n = rec.gear_error_n;
  eg_.e = rec.gear_error_e;
  eg_.phase = rec.gear_error_phase;
  teeth_ = rec.teeth_p;
  whine_ = rec.whine != 0;
  auto mesh_function = [&](MeshFunction &f, int kind, int32_t table, int32_t n, double mean,
                           double single, double dbl, double ratio, double overlap,
                           double smoothing) {
    if (kind < GK_MESH_CONSTANT || kind > GK_MESH_HARMONICS)
      throw Refusal("unknown mesh function kind " + std::to_string(kind));
    if (kind == GK_MESH_TABLE && n < 2) throw Refusal("a mesh table needs 2 values or more");
    f.kind = kind; f.table = sp.dpool + table; f.n = n; f.mean = mean; f.single = single;
    f.dbl = dbl; f.ratio = ratio; f.overlap = overlap; f.smoothing = smoothing;
  };
  mesh_function(stiffness_, rec.stiffness_kind, rec.stiffness_table, rec.stiffness_n,
                rec.stiffness_mean, rec.stiffness_single, rec.stiffness_double,
                rec.stiffness_ratio, rec.stiffness_overlap, rec.stiffness_smoothing);
  mesh_function(ste_, rec.ste_kind, rec.ste_table, rec.ste_n, rec.ste_mean, rec.ste_single,
                rec.ste_double, rec.ste_ratio, rec.ste_overlap, rec.ste_smoothing);
  varies_ = stiffness_.kind != GK_MESH_CONSTANT;
  has_ste_ = ste_.kind != GK_MESH_CONSTANT;
  if ((varies_ || has_ste_) && teeth_ < 1) throw Refusal("a varying mesh needs the teeth");
  for (int i = 0; i < 2; ++i) {
    flank_[i].build({pen_[i], w_theta_p_, w_theta_g_, force_[i]});
    ctx.widest_union = std::max(ctx.widest_union, flank_[i].idx.size());
    // K_t += k u w^T: u the force row, w the penetration row (Hunt-Crossley: k and
    // c = 0, GearImpact.tangent)
    slot_[i] = ctx.add_slot(force_[i], pen_[i], k_, c_);
  }
  state_bits = 2;
}

void GearImpact::errors(const double *q, double &E, double &sp, double &sg) const {
  double Ep, dEp, Eg, dEg;
  const double theta_p = w_theta_p_.dot(q);
  ep_.eval(theta_p, Ep, dEp);
  eg_.eval(sigma_g_ * w_theta_g_.dot(q), Eg, dEg);
  if (has_ste_) {
    double e, de;
    ste_.eval(mesh_phase(teeth_, theta_p), e, de);
    E = Ep - Eg + e;
    sp = dEp + de * (double)teeth_ / TWO_PI;
  } else {
    E = Ep - Eg;
    sp = dEp;
  }
  sg = -sigma_g_ * dEg;
}

void GearImpact::load(int i, double dpen, const double *v, double sp, double sg, double k,
                      Workspace &ws, double &spring, double &total) const {
  const double sign = i == 0 ? 1.0 : -1.0;
  const Union &u = flank_[i];
  const size_t m = u.idx.size();
  const double *pen = u.cols[0].data(), *wtp = u.cols[1].data(), *wtg = u.cols[2].data();
  double *grad = ws.grad.data();
  bool plain = sp == 0.0 && sg == 0.0;
  double gv = 0.0;
  for (size_t kk = 0; kk < m; ++kk) {
    grad[kk] = plain ? pen[kk] : pen[kk] + sign * (sp * wtp[kk] + sg * wtg[kk]);
    gv += grad[kk] * v[u.idx[kk]];
  }
  if (ws.exact) {   // grad @ v over the whole row, as numpy does
    double *g = ws.dense.data();
    std::fill(g, g + ws.n, 0.0);
    for (size_t kk = 0; kk < m; ++kk) g[u.idx[kk]] = grad[kk];
    gv = blas_dot(ws.n, g, v);
  }
  spring = k * dpen;
  total = std::max(unclamped(spring, gv), 0.0);
  ws.grad_dot_v = gv;
}

void GearImpact::forces(double t, const double *q, const double *v, double *f_c,
                        double *f_n, uint8_t *bits, Workspace &ws) const {
  double E, sp, sg;
  errors(q, E, sp, sg);
  const double k = stiffness(q);
  for (int i = 0; i < 2; ++i) {
    double dpen = penetration(i, q, E);
    bits[state_off + i] = 0;
    if (dpen <= 0.0) continue;
    double spring, total;
    load(i, dpen, v, sp, sg, k, ws, spring, total);
    const double cons = conservative(spring, dpen);
    const Union &u = flank_[i];
    const double *wf = u.cols[3].data(), *grad = ws.grad.data();
    // The load acts at the pitch point along m (wf); -k_ref d grad has the potential
    // k_ref d^2 / 2, the rest is non-conservative (gear.py evaluate).
    for (size_t kk = 0; kk < u.idx.size(); ++kk) {
      f_c[u.idx[kk]] -= cons * grad[kk];
      f_n[u.idx[kk]] -= total * wf[kk] - cons * grad[kk];
    }
    bits[state_off + i] = total > 0.0;
  }
}

// gear.py evaluate_in: a flank held on keeps its law W without the clamp or the d > 0
// test, a flank held off carries nothing (an open flank with d > 0 books k d in f_c and
// -k d in f_n, as evaluate does); both flanks follow `mode` once the element is held.
void GearImpact::forces_held(double t, const double *q, const double *v, double *f_c,
                             double *f_n, uint8_t *bits, const int8_t *mode,
                             Workspace &ws) const {
  if (mode[state_off] < 0) {
    forces(t, q, v, f_c, f_n, bits, ws);
    return;
  }
  double E, sp, sg;
  errors(q, E, sp, sg);
  const double k = stiffness(q);
  for (int i = 0; i < 2; ++i) {
    const bool on = mode[state_off + i] > 0;
    bits[state_off + i] = on;
    double dpen = penetration(i, q, E);
    if (!on && dpen <= 0.0) continue;
    double spring, total;
    load(i, dpen, v, sp, sg, k, ws, spring, total);
    const double W = unclamped(spring, ws.grad_dot_v);
    const double cons = conservative(spring, dpen);
    const Union &u = flank_[i];
    const double *wf = u.cols[3].data(), *grad = ws.grad.data();
    for (size_t kk = 0; kk < u.idx.size(); ++kk) {
      f_c[u.idx[kk]] -= cons * grad[kk];
      if (on)
        f_n[u.idx[kk]] -= W * wf[kk] - cons * grad[kk];
      else
        f_n[u.idx[kk]] += cons * grad[kk];
    }
  }
}

// gear.py FlankOnset.rows: flank i held on its onset surface d = 0, the tooth load its
// unknown, in [0, max(k d + C_g d', 0)]. None for Hunt-Crossley (gear.py surface): its
// force is continuous at onset.
bool GearImpact::surface(int i, const double *q, const double *v, double &g, double *w,
                         double *n_row, double &hi, Workspace &ws) const {
  if (hunt_crossley_) return false;
  double E, sp, sg;
  errors(q, E, sp, sg);
  double dpen = penetration(i, q, E);
  double spring, total;
  load(i, dpen, v, sp, sg, stiffness(q), ws, spring, total);
  const Union &u = flank_[i];
  const double *wf = u.cols[3].data(), *grad = ws.grad.data();
  std::fill(w, w + ws.n, 0.0);
  std::fill(n_row, n_row + ws.n, 0.0);
  for (size_t kk = 0; kk < u.idx.size(); ++kk) {
    w[u.idx[kk]] = grad[kk];
    n_row[u.idx[kk]] = -wf[kk];      // the load acts against the flank's m
  }
  g = dpen;
  hi = std::max(unclamped(spring, ws.grad_dot_v), 0.0);
  return true;
}

// gear.py GearImpact.switching: per flank min(k' d, W) [N], k' = max(k, 1 N/m), W the
// unclamped load: positive exactly when the flank carries load (d > 0 and W > 0), d while it
// approaches and W while a damped contact separates, so that onset and no-pull lift-off are
// zeros of one continuous function. d' by load()'s arithmetic, which is evaluate's.
void GearImpact::switching(const double *q, const double *v, double *out,
                           Workspace &ws) const {
  double E, sp, sg;
  errors(q, E, sp, sg);
  const double scale = std::max(k_, 1.0);
  const double k = stiffness(q);
  for (int i = 0; i < 2; ++i) {
    const double dpen = penetration(i, q, E);
    double spring, total;
    load(i, dpen, v, sp, sg, k, ws, spring, total);
    out[i] = std::min(scale * dpen, unclamped(spring, ws.grad_dot_v));
  }
}

double GearImpact::potential(const double *q) const {
  double E, sp, sg;
  errors(q, E, sp, sg);
  double V = 0.0;
  for (int i = 0; i < 2; ++i) {
    double dpen = penetration(i, q, E);
    if (dpen > 0.0) V += 0.5 * k_ * (dpen * dpen);
  }
  return V;
}

int GearImpact::signals(double t, const double *q, const double *v, const double *a,
                        double *out, Workspace &ws) const {
  double E, sp, sg;
  errors(q, E, sp, sg);
  const double S_kin = w_S_.dot(q), k = stiffness(q);
  double S = S_kin + E;
  double Bf = S - (pen_[0].dot(q) + E - B0_);
  double Br = -S - (pen_[1].dot(q) - E - B0_);
  double tot[2] = {0, 0}, damp[2] = {0, 0};
  for (int i = 0; i < 2; ++i) {
    double dpen = penetration(i, q, E);
    if (dpen <= 0.0) continue;
    double spring, total;
    load(i, dpen, v, sp, sg, k, ws, spring, total);
    tot[i] = total;
    damp[i] = total - spring;
  }
  double state = (tot[0] > 0 ? 1.0 : 0.0) - (tot[1] > 0 ? 1.0 : 0.0);
  out[0] = S;                      // _S_m
  out[1] = Bf;                     // _backlash_forward_m
  out[2] = Br;                     // _backlash_reverse_m
  out[3] = tot[0] - tot[1];        // _impact_force_N
  out[4] = damp[0] - damp[1];      // _damping_force_N
  out[5] = state;                  // _contact_state
  out[6] = w_theta_p_.dot(a);      // _pinion_accel_rad_per_s2
  out[7] = w_theta_g_.dot(a);      // _gear_accel_rad_per_s2
  if (!whine_) return 8;
  out[8] = k;                      // _mesh_stiffness_N_per_m
  out[9] = S_kin;                  // _dte_m: S without the errors
  return 10;
}

}  // namespace

std::unique_ptr<Element> make_element(const Records &records, int32_t at, BuildContext &ctx) {
  const int32_t kind = records.kind(at);
  switch (kind) {
    case GK_UNBALANCE:
      return std::make_unique<Unbalance>(records.get<gk_unbalance>(at), ctx);
    case GK_BILINEAR:
      return std::make_unique<BilinearAxial>(records.get<gk_bilinear>(at), ctx);
    case GK_QUADLOSS:
      return std::make_unique<QuadraticLoss>(records.get<gk_quadratic_loss>(at), ctx);
    case GK_MOTOR:
      return std::make_unique<MotorTorque>(records.get<gk_motor>(at), ctx);
    case GK_MOTOR_REACTION:
      return std::make_unique<MotorReaction>(records.get<gk_motor_reaction>(at), ctx);
    case GK_GYRO:
      return std::make_unique<Gyroscopic>(records.get<gk_gyroscopic>(at), ctx);
    case GK_GEAR:
      return std::make_unique<GearImpact>(records.get<gk_gear>(at), ctx);
  }
  throw Refusal("unknown nonlinear element kind " + std::to_string(kind));
}

}  // namespace gk
