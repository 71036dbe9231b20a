// GEARS kernel: the step (Newton iteration, halving, energy audit) and the time loop (see run.h).

#include "run.h"

#include <algorithm>
#include <cmath>

namespace gk {

// Round-off level of residual entry i (NewmarkStepper._roundoff): 64 eps times the size
// of the terms before they cancel, |M| acc + |C| |v1| + |K| (|q0| + |delta|), with the
// whole matrices' entries.
// The sizes are formed here, entry by entry, from the step's state (ro_*).
double Run::roundoff(int i) const {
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

// Whether an entry of group gi above ``level`` stays above its round-off level.
bool Run::above_roundoff(int gi, double level) const {
  for (int32_t i : group_rows[gi]) {
    const double ar = std::fabs(r[i]);
    if (ar > level && ar > roundoff(i)) return true;
  }
  return false;
}

// ------------------------------------------------------------------- one step
// Newmark's step from s0 over dt into s1; returns 0 (converged, *iters set), 1
// (non-finite unbalanced force) or 2 (no convergence).
int Run::step(const State &s0, double dt, State &s1, int &iters) {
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
bool Run::advance(const State &s, double dt, int halvings_left, int depth, State &out,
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

// ------------------------------------------------------------------- the loop
// EnergyAudit.update; returns the mechanical energy E of s1.
double Run::audit(const State &s0, const State &s1) {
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

void Run::publish() {
  st.t = cur.t;
  st.energy_residual_J = residual;
  st.energy_residual_max_J = residual_max;
  st.energy_scale_J = std::max(W_in, E_max);
  st.factorizations = factorizations;
  st.dense_fallbacks = dense_fallbacks;
}

int Run::run(double budget) {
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

}  // namespace gk
