// GEARS kernel: the build of a run from its spec, and the C ABI (see run.h).

#include "run.h"

#include <cstdio>
#include <cstring>
#include <memory>
#include <string>

namespace gk {

Row Run::row(int32_t r) {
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

}  // namespace gk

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
      auto R = std::make_unique<gk::Run>();
      if (gk::build(*R, spec, why)) return R.release();
    } catch (const std::exception &exc) {
      why = exc.what();
    }
  }
  if (err && errlen > 0) std::snprintf(err, errlen, "%s", why.c_str());
  return nullptr;
}

int32_t gk_run(void *run, double wall_budget_s, gk_status *status) {
  gk::Run *R = static_cast<gk::Run *>(run);
  int32_t s;
  try {
    s = R->run(wall_budget_s);
  } catch (const std::exception &) {
    R->st.state = s = 3;
  }
  if (status) *status = R->st;
  return s;
}

void gk_destroy(void *run) { delete static_cast<gk::Run *>(run); }

}  // extern "C"
