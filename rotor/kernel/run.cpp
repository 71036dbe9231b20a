// GEARS kernel: a run (run.h): its build from the spec and the time loop (integrate of
// rotor/integrators/base.py).

#include "run.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <utility>

#include "events.h"
#include "partitioned.h"

namespace gk {

void Run::build(const gk_spec &spec) {
  sp_ = spec;
  const gk_spec &sp = sp_;
  const int n = sp.n;
  model_.build(sp);
  recorder_.build(sp, model_);
  solver_.build(model_, sp);
  stepper_.build(model_, solver_, sp);
  // the initial state: consistent acceleration and its f_n from Python, C v and K q here
  cur_.resize(n);
  cur_.t = sp.t0;
  std::memcpy(cur_.q.data(), sp.q0, sizeof(double) * n);
  std::memcpy(cur_.v.data(), sp.v0, sizeof(double) * n);
  std::memcpy(cur_.a.data(), sp.a0, sizeof(double) * n);
  std::memcpy(cur_.fn.data(), sp.fn0, sizeof(double) * n);
  Vec Ma(n, 0.0);
  model_.linear_terms(cur_.a.data(), cur_.v.data(), cur_.q.data(), Ma.data(), cur_.Cv.data(),
                      cur_.Kq.data());
  // The initial state's discrete states (initial_state's model.forces: newmark-events holds
  // them in its first step), and F0 of generalized-alpha's first step (no step made the
  // initial state, so its forces are evaluated: GeneralizedAlphaStepper._old_forces); f_n
  // is Python's, from the same law.
  {
    Vec fn(n, 0.0);
    cur_.bits.assign(model_.n_state_bits, 0);
    model_.forces(sp.t0, cur_.q.data(), cur_.v.data(), cur_.fc.data(), fn.data(),
                  cur_.bits.data());
  }
  total_steps_ = sp.n_steps + (sp.last_h > 0.0 ? 1 : 0);
}

int Run::run(double budget) {
  double w0 = now_s();
  if (!started_) {
    started_ = true;
    audit_.start(model_, cur_);
    recorder_.record(cur_, 0, st);
  }
  State next;
  next.resize(model_.n);
  int64_t chunk = 0;
  while (!finished_ && !failed_) {
    if (k_next_ > total_steps_) { finished_ = true; break; }
    if (!step(next)) {
      failed_ = true;
      break;
    }
    ++k_next_;
    if (budget > 0 && ++chunk % 256 == 0 && now_s() - w0 > budget) break;
  }
  publish();
  st.state = failed_ ? 2 : (finished_ ? 1 : 0);
  st.wall_s += now_s() - w0;
  return st.state;
}

// Step k_next_ onto the grid (n_steps of dt, then one of last_h), check the new state
// (finite, its energy finite and within its budget), book and record it.
bool Run::step(State &next) {
  const gk_spec &sp = sp_;
  const int64_t k = k_next_;
  double h = k <= sp.n_steps ? sp.dt : sp.last_h;
  double t1 = k <= sp.n_steps ? sp.t0 + (double)k * sp.dt : sp.t_end;
  int64_t its = 0, halv = 0;
  if (!stepper_.advance(cur_, h, sp.max_halvings, 0, next, its, halv)) {
    const StepFailure &f = stepper_.failure;
    st.fail_kind = 1;
    st.fail_t = f.t;
    st.fail_dt = f.dt;
    st.fail_depth = f.depth;
    st.why_kind = f.why_kind;
    st.why_t1 = f.why_t1;
    st.why_dt = f.why_dt;
    st.why_load = f.why_load;
    st.why_hi = f.why_hi;
    st.why_substep = f.sub;
    st.why_exchanges = f.exchanges;
    st.why_first_m = f.first;
    st.why_last_m = f.last;
    return false;
  }
  next.t = t1;
  bool fin = true;
  for (int i = 0; i < model_.n && fin; ++i)
    if (!std::isfinite(next.q[i]) || !std::isfinite(next.v[i])) fin = false;
  if (!fin) {
    st.fail_kind = 2;
    st.fail_t = t1;
    return false;
  }
  double E = audit_.update(cur_, next, stepper_.booked ? &stepper_.work : nullptr);
  if (!std::isfinite(E)) {
    st.fail_kind = 3;
    st.fail_t = t1;
    return false;
  }
  // EnergyAudit.gain: E over |E0| + the positive work put in
  double budget_J = audit_.budget();
  double gain = budget_J > 0.0 ? E / budget_J : 0.0;
  if (gain > sp.energy_gain_limit) {
    st.fail_kind = 4;
    st.fail_t = t1;
    st.fail_E = E;
    st.fail_gain = gain;
    return false;
  }
  std::swap(cur_, next);
  ++st.steps;
  st.iterations += its;
  st.halvings += halv;
  st.max_iterations = std::max<int32_t>(st.max_iterations, (int32_t)its);
  recorder_.record(cur_, (int)its, st);
  return true;
}

void Run::publish() {
  st.t = cur_.t;
  st.energy_residual_J = audit_.residual;
  st.energy_residual_max_J = audit_.residual_max;
  st.energy_scale_J = std::max(audit_.W_in, audit_.E_max);
  st.factorizations = solver_.factorizations;
  st.dense_fallbacks = solver_.dense_fallbacks;
  if (const Partitioned *p = stepper_.partitioned()) {
    st.factorizations += p->housing_factorizations;     // PartitionedStepper.factorizations
    st.interface_exchanges = p->interface_exchanges;
    st.interface_steps = p->steps_taken;
    st.interface_max = p->max_exchanges;
  }
  if (const EventStats *ev = stepper_.event_stats()) {
    st.events = ev->events;
    st.event_location_substeps = ev->location_substeps;
    st.event_max_per_step = ev->max_per_step;
    st.event_limit_reached = ev->limit_reached;
    st.event_min_substep_clamps = ev->min_substep_clamps;
    st.event_unconfirmed = ev->unconfirmed;
    st.event_plain_pieces = ev->plain_pieces;
  }
}

}  // namespace gk
