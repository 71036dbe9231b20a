// GEARS kernel: the recorder (see run.h).

#include "run.h"

#include <algorithm>
#include <cstring>

namespace gk {

// ------------------------------------------------------------------- recording
bool Run::due(double t, double next_t) { return t >= next_t - 1e-12 * std::max(1.0, t); }

void Run::record(const State &s, int iterations) {
  if (sp.state_interval > 0.0 && due(s.t, next_state)) {
    next_state = s.t + sp.state_interval;
    if (st.n_states < sp.state_cap) {
      sp.state_t_out[st.n_states] = s.t;
      std::memcpy(sp.state_q_out + st.n_states * n, s.q.data(), sizeof(double) * n);
      ++st.n_states;
    }
  }
  if (sp.sample_interval > 0.0 && !due(s.t, next_sample)) return;
  next_sample = s.t + sp.sample_interval;
  if (st.n_samples >= sp.sig_cap) return;
  double *out = sample_row.data();
  int col = 0;
  const double *q = s.q.data(), *v = s.v.data(), *a = s.a.data();
  for (const SigOp &op : sig) {
    switch (op.kind) {
      case GK_SIG_TIME: out[col++] = s.t; break;
      case GK_SIG_ITER: out[col++] = (double)iterations; break;
      case GK_SIG_MEAN_V: {   // v[idx].mean()
        const int32_t *ix = sp.ipool + op.i[1];
        double *vs = tmp.data();
        for (int32_t k = 0; k < op.i[2]; ++k) vs[k] = v[ix[k]];
        out[col++] = np_pairwise_sum(vs, op.i[2]) / (double)op.i[2];
        break;
      }
      case GK_SIG_ROW: {
        const double *x = op.i[2] == 0 ? q : (op.i[2] == 1 ? v : a);
        out[col++] = op.r[0].dot(x);
        break;
      }
      case GK_SIG_BEARING:
        col += bearing_signals(op.r, op.d, op.i[4] != 0, q, v, out + col);
        break;
      case GK_SIG_ELEMENT:
        col += element_signals(nl[op.i[1]], s.t, q, v, a, out + col);
        break;
    }
  }
  // column-major: each signal's samples are contiguous
  for (int j = 0; j < sp.n_signals; ++j)
    sp.sig_out[(size_t)j * sp.sig_cap + st.n_samples] = out[j];
  ++st.n_samples;
}

}  // namespace gk
