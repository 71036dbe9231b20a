// GEARS kernel: the build of a run from its spec, and the C ABI (see run.h).

#include "run.h"

#include <cstddef>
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

// The kind (first field) of the record at byte `at` of the spec's records.
bool record_kind(const gk_spec &sp, int32_t at, int &kind, std::string &err) {
  if (at < 0 || at % 8 != 0 || (int64_t)at + (int64_t)sizeof(int32_t) > sp.records_size) {
    err = "a record offset outside the records: " + std::to_string(at);
    return false;
  }
  int32_t k;
  std::memcpy(&k, sp.records + at, sizeof(k));
  kind = k;
  return true;
}

// The record at byte `at` (copied: the records are bytes, not typed memory).
template <class Record>
bool read_record(const gk_spec &sp, int32_t at, Record &rec, std::string &err) {
  if ((int64_t)at + (int64_t)sizeof(Record) > sp.records_size) {
    err = "a record that ends past the records, at " + std::to_string(at);
    return false;
  }
  std::memcpy(&rec, sp.records + at, sizeof(Record));
  return true;
}

template <class Record>
bool motor_law(const gk_spec &sp, const Record &rec, MotorLaw &m, std::string &err) {
  m.law = rec.law;
  m.speeds = sp.dpool + rec.table;
  m.torques = sp.dpool + rec.table + rec.n_table;
  m.n = rec.n_table;
  m.pulsating = rec.pulsating != 0;
  m.T_s = rec.T_s;
  m.omega_0 = rec.omega_0;
  m.f_mains = rec.f_mains;
  m.t_on = rec.t_on;
  if (m.law == GK_MOTOR_TABLE && m.n < 1) {
    err = "motor table without entries";
    return false;
  }
  return true;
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
    Element &e = R.nl[k];
    const int32_t at = sp.nl_at[k];
    if (!record_kind(sp, at, e.kind, err)) return false;
    switch (e.kind) {
      case GK_UNBALANCE: {
        gk_unbalance rec;
        if (!read_record(sp, at, rec, err)) return false;
        e.r[0] = R.row(rec.w_theta);
        e.r[1] = R.row(rec.w2);
        e.r[2] = R.row(rec.w3);
        e.d[0] = rec.me;
        e.d[1] = rec.phase;
        e.un[0].build({e.r[1], e.r[2]});
        break;
      }
      case GK_BILINEAR: {
        gk_bilinear rec;
        if (!read_record(sp, at, rec, err)) return false;
        e.r[0] = R.row(rec.wa);
        e.r[1] = R.row(rec.w2);
        e.r[2] = R.row(rec.w3);
        e.has_a = rec.has_knee != 0;
        const double d[8] = {rec.dk, rec.knee, rec.k1, rec.k2, rec.a, rec.c_a, rec.k_r, rec.c_r};
        std::memcpy(e.d, d, sizeof(d));
        e.state_bits = 1;
        Slot s;
        s.u = e.r[0];
        s.w = e.r[0];
        s.k = rec.dk;
        s.c = 0.0;
        e.slot[0] = (int32_t)R.slots.size();
        R.slots.push_back(s);
        break;
      }
      case GK_QUADLOSS: {
        gk_quadratic_loss rec;
        if (!read_record(sp, at, rec, err)) return false;
        e.r[0] = R.row(rec.w);
        e.d[0] = rec.c;
        break;
      }
      case GK_MOTOR: {
        gk_motor rec;
        if (!read_record(sp, at, rec, err)) return false;
        e.r[0] = R.row(rec.w);
        if (!motor_law(sp, rec, e.motor, err)) return false;
        break;
      }
      case GK_MOTOR_REACTION: {
        gk_motor_reaction rec;
        if (!read_record(sp, at, rec, err)) return false;
        e.r[0] = R.row(rec.w);
        e.r[1] = R.row(rec.u);
        if (!motor_law(sp, rec, e.motor, err)) return false;
        break;
      }
      case GK_GYRO: {
        gk_gyroscopic rec;
        if (!read_record(sp, at, rec, err)) return false;
        e.g_ptr = sp.ipool + rec.g_ptr;
        e.g_col = sp.ipool + rec.g_col;
        e.g_val = sp.dpool + rec.g_val;
        e.speed = sp.ipool + rec.speed;
        e.n_speed = rec.n_speed;
        if (sp.exact) e.g_dense = sp.dpool + rec.g_dense;
        if (e.n_speed < 1) { err = "gyroscopic element without speed DOFs"; return false; }
        break;
      }
      case GK_GEAR: {
        gk_gear rec;
        if (!read_record(sp, at, rec, err)) return false;
        const int32_t rows[7] = {rec.pen_forward, rec.pen_reverse, rec.force_forward,
                                 rec.force_reverse, rec.w_S, rec.w_theta_p, rec.w_theta_g};
        for (int j = 0; j < 7; ++j) e.r[j] = R.row(rows[j]);
        e.ep.kind = rec.pinion_error_kind;
        e.ep.table = sp.dpool + rec.pinion_error_table;
        e.ep.n = rec.pinion_error_n;
        e.ep.e = rec.pinion_error_e;
        e.ep.phase = rec.pinion_error_phase;
        e.eg.kind = rec.gear_error_kind;
        e.eg.table = sp.dpool + rec.gear_error_table;
        e.eg.n = rec.gear_error_n;
        e.eg.e = rec.gear_error_e;
        e.eg.phase = rec.gear_error_phase;
        e.d[0] = rec.k;
        e.d[1] = rec.c;
        e.d[2] = rec.B0;
        e.d[3] = rec.sigma_g;
        for (int i = 0; i < 2; ++i) {
          e.un[i].build({e.r[i], e.r[5], e.r[6], e.r[2 + i]});
          max_union = std::max(max_union, e.un[i].idx.size());
          Slot s;
          s.u = e.r[2 + i];      // force row
          s.w = e.r[i];          // penetration row
          s.k = rec.k;
          s.c = rec.c;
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
    const int32_t at = sp.sig_at[k];
    if (!record_kind(sp, at, op.kind, err)) return false;
    switch (op.kind) {
      case GK_SIG_TIME: case GK_SIG_ITER: cols += 1; break;
      case GK_SIG_MEAN_V: {
        gk_sig_mean_v rec;
        if (!read_record(sp, at, rec, err)) return false;
        op.i[1] = rec.idx;
        op.i[2] = rec.n;
        cols += 1;
        break;
      }
      case GK_SIG_ROW: {
        gk_sig_row rec;
        if (!read_record(sp, at, rec, err)) return false;
        op.r[0] = R.row(rec.row);
        op.i[2] = rec.quantity;
        cols += 1;
        break;
      }
      case GK_SIG_BEARING: {
        gk_sig_bearing rec;
        if (!read_record(sp, at, rec, err)) return false;
        op.r[0] = R.row(rec.wa);
        op.r[1] = R.row(rec.w2);
        op.r[2] = R.row(rec.w3);
        op.i[4] = rec.has_knee;
        const double d[6] = {rec.k1, rec.k2, rec.a, rec.c_a, rec.k_r, rec.c_r};
        std::memcpy(op.d + 2, d, sizeof(d));
        cols += 4;
        break;
      }
      case GK_SIG_ELEMENT: {
        gk_sig_element rec;
        if (!read_record(sp, at, rec, err)) return false;
        op.i[1] = rec.element;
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

// gk_record_fields()'s table: every record's fields as this library lays them out.
const std::vector<gk_field_info> &field_table() {
  static const std::vector<gk_field_info> table = [] {
    std::vector<gk_field_info> t;
    const char *family = "element";
#define GK_DESCRIBE_FIELD_(type, name)                                                    \
  t.push_back({record, family, code, (int32_t)sizeof(S), #name, #type,                    \
               (int32_t)offsetof(S, name), (int32_t)sizeof(S::name)});
#define GK_DESCRIBE_RECORD_(code_, NAME, name_, FIELDS) \
  {                                                      \
    using S = gk_##name_;                                \
    const char *record = #name_;                         \
    const int32_t code = code_;                          \
    GK_DESCRIBE_FIELD_(int32_t, kind)                    \
    FIELDS(GK_DESCRIBE_FIELD_)                           \
  }
    GK_ELEMENT_RECORDS(GK_DESCRIBE_RECORD_)
    family = "signal";
    GK_SIGNAL_RECORDS(GK_DESCRIBE_RECORD_)
    return t;
  }();
  return table;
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

int32_t gk_record_fields(const gk_field_info **fields) {
  const std::vector<gk_field_info> &t = gk::field_table();
  if (fields) *fields = t.data();
  return (int32_t)t.size();
}

int32_t gk_constants(const gk_constant_info **constants) {
#define GK_DESCRIBE_CONSTANT_(NAME, value) {#NAME, value},
  static const gk_constant_info table[] = {GK_CONSTANTS(GK_DESCRIBE_CONSTANT_)};
  if (constants) *constants = table;
  return (int32_t)(sizeof(table) / sizeof(table[0]));
}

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
