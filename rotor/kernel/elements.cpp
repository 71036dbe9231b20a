// GEARS kernel: the elements' force laws, potentials and signals (see run.h).

#include "run.h"

#include <algorithm>
#include <cmath>

namespace gk {

// ------------------------------------------------------------------------ forces
// f_c, f_n at (t, q, v) as RotorModel.forces; sets the discrete-state bits.
void Run::forces(double t, const double *q, const double *v, double *f_c, double *f_n,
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

void Run::gear_errors(const Element &e, const double *q, double &E, double &sp_, double &sg) const {
  double Ep, dEp, Eg, dEg;
  e.ep.eval(e.r[5].dot(q), Ep, dEp);
  e.eg.eval(e.d[3] * e.r[6].dot(q), Eg, dEg);
  E = Ep - Eg;
  sp_ = dEp;
  sg = -e.d[3] * dEg;
}

// Union columns of flank i: 0 pen, 1 w_theta_p, 2 w_theta_g, 3 force.
void Run::gear_forces(Element &e, const double *q, const double *v, double *f_c, double *f_n,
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
double Run::dense_grad_dot(const Union &u, const double *grad, const double *v) {
  double *g = dense_tmp.data();
  std::fill(g, g + n, 0.0);
  for (size_t kk = 0; kk < u.idx.size(); ++kk) g[u.idx[kk]] = grad[kk];
  return blas_dot(n, g, v);
}

// 0.5 q K q + the nonlinear potentials (RotorModel.potential); Kq = K q
double Run::potential(const double *q, const double *Kq) {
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

double Run::energy(const State &s) {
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

// bearing_<name>_axial_N, _radial2_N, _radial3_N, _axial_e_m (rotor/elements.py)
// d: [2] k1, [3] k2, [4] a, [5] c_a, [6] k_r, [7] c_r
int Run::bearing_signals(const Row *r, const double *d, bool has_a, const double *q,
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

int Run::element_signals(Element &e, double t, const double *q, const double *v, const double *a,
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

}  // namespace gk
