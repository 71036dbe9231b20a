// GEARS kernel: the serialised model (model.h).

#include "model.h"

#include <algorithm>
#include <cmath>

namespace gk {

void Model::build(const gk_spec &sp) {
  sp_ = &sp;
  n = sp.n;
  exact = sp.exact != 0;
  if (exact && !(sp.dense_m && sp.dense_c && sp.dense_k && sp.dense_am && sp.dense_ac &&
                 sp.dense_ak && sp.dense_rows))
    throw Refusal("exact mode without the dense matrices and rows");
  build_matrices();
  rows.init(sp);
  build_elements();
  n_groups = sp.n_groups;
  for (int i = 0; i < n; ++i)
    if (sp.group[i] < 0 || sp.group[i] >= n_groups) throw Refusal("bad DOF group");
  group_rows.assign(n_groups, {});
  for (int i = 0; i < n; ++i) group_rows[sp.group[i]].push_back(i);
  half_v_.assign(n, 0.0);
  Mv_.assign(n, 0.0);
}

void Model::build_matrices() {
  const gk_spec &sp = *sp_;
  M.n = n; M.ptr = sp.m_ptr; M.col = sp.m_col;
  CK.n = n; CK.ptr = sp.ck_ptr; CK.col = sp.ck_col;
  absM.resize(sp.m_ptr[n]);
  for (int32_t p = 0; p < sp.m_ptr[n]; ++p) absM[p] = std::fabs(sp.m_val[p]);
  absC.resize(sp.ck_ptr[n]);
  absK.resize(sp.ck_ptr[n]);
  for (int32_t p = 0; p < sp.ck_ptr[n]; ++p) {
    absC[p] = std::fabs(sp.c_val[p]);
    absK[p] = std::fabs(sp.k_val[p]);
  }
  MCK_.build(n, sp.m_ptr, sp.m_col, sp.m_val, sp.rs_ptr, sp.rs_col, sp.rsc_val, sp.rsk_val);
}

void Model::build_elements() {
  const gk_spec &sp = *sp_;
  // permanent rank-one terms first (solver 1), then the elements' tangent slots
  n_perm = sp.solver == 1 ? sp.n_perm : 0;
  for (int32_t j = 0; j < n_perm; ++j) {
    Slot s;
    s.u = rows.row(sp.perm_i[2 * j]);
    s.w = rows.row(sp.perm_i[2 * j + 1]);
    s.k = sp.perm_d[2 * j];
    s.c = sp.perm_d[2 * j + 1];
    slots.push_back(s);
  }
  const Records records(sp);
  BuildContext ctx{sp, rows, slots};
  elements.clear();
  bit_owner.clear();
  for (int32_t k = 0; k < sp.n_nl; ++k) {
    elements.push_back(make_element(records, sp.nl_at[k], ctx));
    Element &e = *elements.back();
    e.state_off = n_state_bits;
    n_state_bits += e.state_bits;
    for (int32_t b = 0; b < e.state_bits; ++b) bit_owner.push_back(k);
    n_switching += e.n_switching();
  }
  ws.n = n;
  ws.exact = exact;
  ws.tmp.assign(n, 0.0);
  ws.grad.assign(ctx.widest_union, 0.0);
  ws.dense.assign(n, 0.0);
}

void Model::forces(double t, const double *q, const double *v, double *f_c, double *f_n,
                   uint8_t *bits) {
  std::fill(f_c, f_c + n, 0.0);
  std::fill(f_n, f_n + n, 0.0);
  for (const auto &e : elements) e->forces(t, q, v, f_c, f_n, bits, ws);
}

void Model::forces_held(double t, const double *q, const double *v, double *f_c,
                        double *f_n, uint8_t *bits, const int8_t *mode) {
  std::fill(f_c, f_c + n, 0.0);
  std::fill(f_n, f_n + n, 0.0);
  for (const auto &e : elements) e->forces_held(t, q, v, f_c, f_n, bits, mode, ws);
}

void Model::linear_terms(const double *a, const double *v, const double *q, double *Ma,
                         double *Cv, double *Kq) {
  const gk_spec &sp = *sp_;
  if (exact) {
    blas_mv(n, sp.dense_m, a, Ma);
    blas_mv(n, sp.dense_c, v, Cv);
    blas_mv(n, sp.dense_k, q, Kq);
    return;
  }
  // C, K on the residual pattern: the whole matrices, or (solver 1) the base without the
  // housed bearings, whose rank-one terms are added after (the housing's block is dense
  // only through them).
  MCK_.mul(a, v, q, Ma, Cv, Kq);
  for (int32_t j = 0; j < n_perm; ++j) {
    const Slot &t = slots[j];
    t.u.axpy2(t.k * t.w.dot(q), Kq, t.c * t.w.dot(v), Cv);
  }
}

void Model::mass_term(const double *a, double *Ma) const {
  const gk_spec &sp = *sp_;
  if (exact) {
    blas_mv(n, sp.dense_m, a, Ma);
    return;
  }
  for (int i = 0; i < n; ++i) {
    double s = 0.0;
    for (int32_t p = M.ptr[i]; p < M.ptr[i + 1]; ++p) s += sp.m_val[p] * a[M.col[p]];
    Ma[i] = s;
  }
}

double Model::potential(const double *q, const double *Kq) {
  double s = 0.0;
  if (exact) {
    double *h = ws.dense.data();
    for (int i = 0; i < n; ++i) h[i] = 0.5 * q[i];
    s = blas_dot(n, h, Kq);
  } else {
    for (int i = 0; i < n; ++i) s += (0.5 * q[i]) * Kq[i];
  }
  double Vn = 0.0;
  for (const auto &e : elements) Vn += e->potential(q);   // + 0.0 for those without
  return s + Vn;
}

double Model::energy(const State &s) {
  const gk_spec &sp = *sp_;
  double vmv = 0.0;
  if (exact) {
    blas_mv(n, sp.dense_m, s.v.data(), Mv_.data());
    for (int i = 0; i < n; ++i) half_v_[i] = 0.5 * s.v[i];
    vmv = blas_dot(n, half_v_.data(), Mv_.data());
  } else {
    for (int i = 0; i < n; ++i) {
      double mv = 0.0;
      for (int32_t p = M.ptr[i]; p < M.ptr[i + 1]; ++p) mv += sp.m_val[p] * s.v[M.col[p]];
      vmv += (0.5 * s.v[i]) * mv;
    }
  }
  return vmv + potential(s.q.data(), s.Kq.data());
}

void Model::switching(const double *q, const double *v, double *out) {
  for (const auto &e : elements) {
    e->switching(q, v, out, ws);
    out += e->n_switching();
  }
}

void Model::active_slots(const uint8_t *bits, std::vector<int32_t> &out) const {
  out.clear();
  for (const auto &e : elements) e->active_slots(bits, out);
}

}  // namespace gk
