// GEARS kernel: the recorder (recorder.h).

#include "recorder.h"

#include <algorithm>
#include <cstring>
#include <string>

namespace gk {

void Recorder::build(const gk_spec &sp, Model &model) {
  sp_ = &sp;
  model_ = &model;
  const Records records(sp);
  ops_.clear();
  int cols = 0;
  for (int32_t k = 0; k < sp.n_sig_ops; ++k) {
    ops_.push_back(op(records, sp.sig_at[k], model));
    const SignalOp &o = ops_.back();
    cols += o.kind == GK_SIG_BEARING ? 4 : (o.kind == GK_SIG_ELEMENT ? o.element->n_signals() : 1);
  }
  if (cols != sp.n_signals)
    throw Refusal("signal columns: the spec says " + std::to_string(sp.n_signals) +
                  ", the ops give " + std::to_string(cols));
  sample_row_.assign(sp.n_signals, 0.0);
  speeds_.assign(model.n, 0.0);
}

// The operation of the record at byte `at`.
SignalOp Recorder::op(const Records &records, int32_t at, Model &model) const {
  SignalOp o;
  o.kind = records.kind(at);
  switch (o.kind) {
    case GK_SIG_TIME: case GK_SIG_ITER: break;
    case GK_SIG_MEAN_V: {
      const gk_sig_mean_v rec = records.get<gk_sig_mean_v>(at);
      o.idx = sp_->ipool + rec.idx;
      o.n = rec.n;
      break;
    }
    case GK_SIG_ROW: {
      const gk_sig_row rec = records.get<gk_sig_row>(at);
      o.r[0] = model.rows.row(rec.row);
      o.quantity = rec.quantity;
      break;
    }
    case GK_SIG_BEARING: {
      const gk_sig_bearing rec = records.get<gk_sig_bearing>(at);
      o.r[0] = model.rows.row(rec.wa);
      o.r[1] = model.rows.row(rec.w2);
      o.r[2] = model.rows.row(rec.w3);
      o.bearing = BearingLaw::of(rec);
      break;
    }
    case GK_SIG_ELEMENT: {
      const gk_sig_element rec = records.get<gk_sig_element>(at);
      if (rec.element < 0 || rec.element >= (int32_t)model.elements.size())
        throw Refusal("signal of an unknown element");
      o.element = model.elements[rec.element].get();
      break;
    }
    default: throw Refusal("unknown signal kind");
  }
  return o;
}

void Recorder::record(const State &s, int iterations, gk_status &st) {
  const gk_spec &sp = *sp_;
  const int n = model_->n;
  if (sp.state_interval > 0.0 && due(s.t, next_state_)) {
    next_state_ = s.t + sp.state_interval;
    if (st.n_states < sp.state_cap) {
      sp.state_t_out[st.n_states] = s.t;
      std::memcpy(sp.state_q_out + st.n_states * n, s.q.data(), sizeof(double) * n);
      ++st.n_states;
    }
  }
  if (sp.sample_interval > 0.0 && !due(s.t, next_sample_)) return;
  next_sample_ = s.t + sp.sample_interval;
  if (st.n_samples >= sp.sig_cap) return;
  double *out = sample_row_.data();
  int col = 0;
  const double *q = s.q.data(), *v = s.v.data(), *a = s.a.data();
  for (const SignalOp &o : ops_) {
    switch (o.kind) {
      case GK_SIG_TIME: out[col++] = s.t; break;
      case GK_SIG_ITER: out[col++] = (double)iterations; break;
      case GK_SIG_MEAN_V: {   // v[idx].mean()
        double *vs = speeds_.data();
        for (int32_t k = 0; k < o.n; ++k) vs[k] = v[o.idx[k]];
        out[col++] = np_pairwise_sum(vs, o.n) / (double)o.n;
        break;
      }
      case GK_SIG_ROW: {
        const double *x = o.quantity == GK_DISPLACEMENT ? q : (o.quantity == GK_VELOCITY ? v : a);
        out[col++] = o.r[0].dot(x);
        break;
      }
      case GK_SIG_BEARING:
        col += o.bearing.signals(o.r[0], o.r[1], o.r[2], q, v, out + col);
        break;
      case GK_SIG_ELEMENT:
        col += o.element->signals(s.t, q, v, a, out + col, model_->ws);
        break;
    }
  }
  // column-major: each signal's samples are contiguous
  for (int j = 0; j < sp.n_signals; ++j)
    sp.sig_out[(size_t)j * sp.sig_cap + st.n_samples] = out[j];
  ++st.n_samples;
}

}  // namespace gk
