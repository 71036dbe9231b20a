// GEARS kernel: the recorder (recorder.cpp), coupling/run/results.py's Recorder: the signals
// every sample_interval [s] and the whole q every state_interval [s], into the spec's
// preallocated buffers. Each signal operation is a record of gk_records.h.
#ifndef GEARS_KERNEL_RECORDER_H
#define GEARS_KERNEL_RECORDER_H

#include <cstdint>
#include <vector>

#include "elements.h"
#include "gears_kernel.h"
#include "linalg.h"
#include "model.h"

namespace gk {

// One signal operation: one or more recorded columns.
struct SignalOp {
  int kind = 0;                      // GK_SIG_*
  Row r[3];                          // SIG_ROW: r[0]; SIG_BEARING: wa, w2, w3
  int quantity = GK_DISPLACEMENT;    // SIG_ROW: of q, v or a
  BearingLaw bearing;                // SIG_BEARING
  const int32_t *idx = nullptr;      // SIG_MEAN_V: the indices of v to average
  int32_t n = 0;
  const Element *element = nullptr;  // SIG_ELEMENT
};

class Recorder {
 public:
  // The operations of the spec's records (Refusal when their columns are not n_signals).
  void build(const gk_spec &sp, Model &model);
  // Records s (its step took `iterations`) when a sample or a state is due.
  void record(const State &s, int iterations, gk_status &st);

 private:
  static bool due(double t, double next_t) { return t >= next_t - 1e-12 * std::max(1.0, t); }
  SignalOp op(const Records &records, int32_t at, Model &model) const;
  const gk_spec *sp_ = nullptr;
  Model *model_ = nullptr;
  std::vector<SignalOp> ops_;
  Vec sample_row_, speeds_;          // one sample; SIG_MEAN_V's gathered speeds
  double next_sample_ = 0.0, next_state_ = 0.0;
};

}  // namespace gk

#endif
