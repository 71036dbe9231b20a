// GEARS kernel: Newmark's method with contact-event location (events.h), a transcription of
// rotor/integrators/events.py. Each routine names the Python one it follows; the vector
// expressions are evaluated element by element in numpy's order (the switching functions
// are a handful of values, the states' q and v the model's DOFs).

#include "events.h"

#include <algorithm>
#include <cmath>

namespace gk {

void EventNewmark::build(Model &model, Newton &newton, const Newmark &newmark,
                         const gk_spec &sp) {
  m_ = &model;
  newton_ = &newton;
  newmark_ = newmark;
  max_events_ = sp.event_max;
  samples_ = std::max(1, (int)sp.event_samples);      // max(1, int(samples))
  min_substep_ = sp.event_min_substep;
  xtol_ = sp.event_xtol;       // (unchecked, as EventNewmarkStepper takes them)
  n_sw_ = model.n_switching;
  const int n = model.n;
  held_.assign(model.n_state_bits, -1);
  b0_.assign(n_sw_, 0);
  for (Vec *v : {&g0_, &g1_, &g_, &g_b_, &memo_g1_, &memo_g0_, &W_lo_, &W_hi_, &G_lo_, &G_hi_,
                 &ip_hi_, &g_trial_})
    v->assign(n_sw_, 0.0);
  for (State *s : {&cur_, &x_, &y_}) {
    s->resize(n);
    s->bits.assign(model.n_state_bits, 0);
  }
  for (Vec *v : {&qh_, &vh_, &zero_, &Ma_}) v->assign(n, 0.0);
  memo_ = false;
  stats = EventStats();
}

// ------------------------------------------------------------------------------ pieces
// EventNewmarkStepper.held_step: Newmark's step of length h from s with every element's
// discrete state held at s's (evaluate_in); a one-off length (keep_factors false) does not
// keep its factors. The sub-step ends at s.t + h.
int EventNewmark::held_step(const State &s, double h, bool keep_factors, State &out,
                            int &iters) {
  for (size_t b = 0; b < held_.size(); ++b) held_[b] = (int8_t)s.bits[b];
  sub = GK_SUBSTEP_HELD;              // its failure reads "newmark-events, held states: "
  return newton_->solve(newmark_, s, h, out, iters, held_.data(), keep_factors);
}

// EventNewmarkStepper.consistent: the state at (t, q, v) of `at` under the elements' own
// law, a = M^-1 (f_c + f_n - C v - K q) on the rows with mass and 0 on the massless ones.
void EventNewmark::consistent(double t, const State &at, State &out) {
  out.t = t;
  out.q = at.q;
  out.v = at.v;
  out.bits.resize(m_->n_state_bits);
  m_->forces(t, out.q.data(), out.v.data(), out.fc.data(), out.fn.data(), out.bits.data());
  // C v and K q (M a of a zero a is not used): the audit's and the next piece's terms
  m_->linear_terms(zero_.data(), out.v.data(), out.q.data(), Ma_.data(), out.Cv.data(),
                   out.Kq.data());
  newton_->consistent_acceleration(out.fc.data(), out.fn.data(), out.Cv.data(), out.Kq.data(),
                                   out.a.data());
}

// EventNewmarkStepper._plain_rest: the rest h of the step as one plain Newmark step (the
// elements' own law, keeping its factors, held on a switching surface at its end as
// NewmarkStepper.step is), its work added to what the step booked so far: the step's own
// when it ended on a surface (end_state), else the trapezoid over it.
int EventNewmark::plain_rest(const State &s, double h, double t_end, int events,
                             int iterations, State &out, int &iters) {
  const double booked = step_work;
  sub = GK_SUBSTEP_STEP;              // "newmark-events: "
  int it = 0;
  const int r = newton_->solve(newmark_, s, h, out, it);
  if (r != Newton::CONVERGED) return r;
  step_work = booked;
  if (newton_->switched) {
    step_work += newton_->switch_work;
  } else {
    book(s, out);
  }
  done(out, t_end, events);
  iters = iterations + it;
  return r;
}

// EventNewmarkStepper._book: the work of f_n - C v over one piece a -> b, trapezoidal as
// base.EnergyAudit books a whole step, with b's f_n under the piece's law.
void EventNewmark::book(const State &a, const State &b) {
  step_work += trapezoid_work(*m_, a, b, scratch_g_, scratch_dq_);
}

// EventNewmarkStepper._done: the step ends at t_end.
void EventNewmark::done(State &s1, double t_end, int events) {
  s1.t = t_end;
  stats.max_per_step = std::max<int64_t>(stats.max_per_step, events);
}

// np.any((g > 0.0) != b0): a switching function's sign changed against the piece's start.
bool EventNewmark::flips(const double *g) const {
  for (int j = 0; j < n_sw_; ++j)
    if ((g[j] > 0.0) != (b0_[j] != 0)) return true;
  return false;
}

// ---------------------------------------------------------------------------- the step
// EventNewmarkStepper.step: a held trial over the rest of the step; if no switching
// function changed sign along it, it is the step; else the first switch is located by
// held sub-steps, the regime switched there with a consistent acceleration, and the loop
// goes on from there. The iterations are every sub-step's.
int EventNewmark::step(const State &s0, double dt, State &out, int &iters) {
  const double t_end = s0.t + dt;
  const State *s = &s0;
  double elapsed = 0.0;
  int iterations = 0, events = 0;
  const double h_min = min_substep_ * dt;
  step_work = 0.0;
  // the switching values carried over from the last step when it returned s0 (_memo): the
  // last step ended without a switch, and its result is where this one starts (integrate
  // and the halving always step from the state last returned)
  const bool memo = memo_;
  memo_ = false;
  if (memo) {
    g0_ = memo_g1_;
    g_b_ = memo_g0_;
    h_b_ = memo_h_;
    history_ = true;
  } else {
    m_->switching(s0.q.data(), s0.v.data(), g0_.data());
    history_ = false;
  }
  while (true) {
    const double h = dt - elapsed;
    if (h <= xtol_ * dt) {
      // The last switch was located at the step's end (its end lies on a switching
      // surface): the step is done, in the new regime.
      if (s != &out) out = *s;
      done(out, t_end, events);
      iters = iterations;
      return Newton::CONVERGED;
    }
    if (h <= h_min || events >= max_events_) {
      if (events >= max_events_) ++stats.limit_reached;
      return plain_rest(*s, h, t_end, events, iterations, out, iters);
    }
    int it = 0;
    int r = held_step(*s, h, events == 0, out, it);
    if (r != Newton::CONVERGED) return r;
    iterations += it;
    for (int j = 0; j < n_sw_; ++j) b0_[j] = g0_[j] > 0.0;
    m_->switching(out.q.data(), out.v.data(), g1_.data());
    bool found = false, have_guess = false;
    double hi = 1.0, guess = 0.0;
    State *hi_state = &out;
    r = detect(*s, out, h, found, hi, hi_state, have_guess, guess, it);
    if (r != Newton::CONVERGED) return r;
    if (!found) {
      if (out.bits != s->bits) {
        // A switch of an element without switching functions: plain Newmark. (Every
        // element of the kernel with discrete states has them: the gear, the bilinear
        // bearing.)
        ++stats.plain_pieces;
        return plain_rest(*s, h, t_end, events, iterations, out, iters);
      }
      // The held law was the elements' law all along: the trial is the Newmark step, with
      // the same f_n and states as their own law gives (evaluate_in's contract).
      book(*s, out);
      done(out, t_end, events);
      memo_g1_ = g1_;
      memo_g0_ = g0_;
      memo_h_ = h;
      memo_ = true;
      iters = iterations;
      return Newton::CONVERGED;
    }
    iterations += it;
    double theta = hi;
    State *piece = hi_state;
    r = locate(*s, h, xtol_ * dt / h, hi, have_guess, guess, theta, piece, it);
    if (r != Newton::CONVERGED) return r;
    iterations += it;
    if (theta * h < h_min) {
      ++stats.min_substep_clamps;
      theta = h_min / h;
      State *dst = piece == &x_ ? &y_ : &x_;
      r = held_step(*s, h_min, false, *dst, it);
      if (r != Newton::CONVERGED) return r;
      piece = dst;
      iterations += it;
    }
    book(*s, *piece);
    elapsed += theta * h;
    consistent(s0.t + elapsed, *piece, cur_);
    s = &cur_;
    m_->switching(cur_.q.data(), cur_.v.data(), g0_.data());
    history_ = false;
    ++events;
    ++stats.events;
  }
}

// ----------------------------------------------------------- detection and location
// EventNewmarkStepper._may_cross_inside: whether a switching function whose ends have the
// same sign may cross zero inside the piece: always without history (the first piece of a
// run or of a halving, or right after a switch); else when its distance from zero at the
// ends is within 4x the chord deviation h^2 |g''| / 8 that its second divided difference
// over this and the previous piece predicts.
bool EventNewmark::may_cross(double h, const Vec &g0, const Vec &g1) const {
  if (!history_) return true;
  for (int j = 0; j < n_sw_; ++j) {
    const double g_tt = 2.0 * ((g1[j] - g0[j]) / h - (g0[j] - g_b_[j]) / h_b_) / (h + h_b_);
    const double margin = 4.0 * h * h * std::fabs(g_tt) / 8.0;
    const double a = std::fabs(g0[j]), b = std::fabs(g1[j]);
    if (std::isnan(a) || std::isnan(b)) continue;     // np.minimum's NaN is never <= margin
    if (std::min(a, b) <= margin) return true;
  }
  return false;
}

// _hermite: q and v at s.t + th h on the cubic Hermite interpolant through (q0, v0, q1, v1).
void EventNewmark::hermite(const State &s, const State &s1, double h, double th, double *q,
                           double *v) const {
  const double th2 = th * th, th3 = th * th * th;
  const double c0 = 2 * th3 - 3 * th2 + 1, c1 = (th3 - 2 * th2 + th) * h,
               c2 = 3 * th2 - 2 * th3, c3 = (th3 - th2) * h;
  const double d0 = (6 * th2 - 6 * th) / h, d1 = 3 * th2 - 4 * th + 1, d2 = 3 * th2 - 2 * th;
  const double *q0 = s.q.data(), *v0 = s.v.data(), *q1 = s1.q.data(), *v1 = s1.v.data();
  const int n = (int)s.q.size();
  for (int i = 0; i < n; ++i) {
    q[i] = c0 * q0[i] + c1 * v0[i] + c2 * q1[i] + c3 * v1[i];
    v[i] = d0 * (q0[i] - q1[i]) + d1 * v0[i] + d2 * v1[i];
  }
}

// EventNewmarkStepper._detect: the bracket of the first sign change along the held trial
// s -> s1. Where no end changed sign and none may cross inside, none; else the signs at
// samples - 1 interior points of the trial's interpolant and at its end, the first change
// bracketed between two of them and its root on the interpolant the first estimate; an
// interior change is confirmed by a held sub-step there (else the end's change, or none:
// event_unconfirmed). found: (hi, G_hi_ the values there, hi_state the sub-step ending
// there, the estimate if any, the iterations spent).
int EventNewmark::detect(const State &s, State &s1, double h, bool &found, double &hi,
                         State *&hi_state, bool &have_guess, double &guess, int &iters) {
  found = false;
  iters = 0;
  if (n_sw_ == 0) return Newton::CONVERGED;
  const bool end_flip = flips(g1_.data());
  if (!end_flip && !may_cross(h, g0_, g1_)) return Newton::CONVERGED;
  // The points in order, stopping at the first whose signs differ from b0 (_detect
  // evaluates them all, then takes the first: the switching functions have no side
  // effects, so this is the same bracket).
  const int n = samples_;
  double th_lo = 0.0, th_k = 1.0;
  G_lo_ = g0_;
  int k = 1;
  bool any = false;
  for (; k <= n; ++k) {
    if (k < n) {
      th_k = (double)k / (double)n;
      hermite(s, s1, h, th_k, qh_.data(), vh_.data());
      m_->switching(qh_.data(), vh_.data(), G_hi_.data());
    } else {
      th_k = 1.0;
      G_hi_ = g1_;
    }
    if (flips(G_hi_.data())) {
      any = true;
      break;
    }
    th_lo = th_k;
    G_lo_.swap(G_hi_);
  }
  if (!any) return Newton::CONVERGED;
  guess = interpolant_root(s, s1, h, th_lo, G_lo_, th_k, G_hi_);
  if (k == n) {
    found = true;
    hi = 1.0;
    G_hi_ = g1_;
    hi_state = &s1;
    have_guess = true;
    return Newton::CONVERGED;
  }
  // An interior sign change on the interpolant: confirm it with a held sub-step.
  int it = 0;
  const int r = held_step(s, th_k * h, false, x_, it);
  if (r != Newton::CONVERGED) return r;
  ++stats.location_substeps;
  m_->switching(x_.q.data(), x_.v.data(), g_.data());
  if (flips(g_.data())) {
    found = true;
    hi = th_k;
    G_hi_ = g_;
    hi_state = &x_;
    have_guess = true;
    iters = it;
    return Newton::CONVERGED;
  }
  if (end_flip) {
    found = true;
    hi = 1.0;
    G_hi_ = g1_;
    hi_state = &s1;
    have_guess = false;
    iters = it;
    return Newton::CONVERGED;
  }
  // Not confirmed: below the step's resolution, the trial is accepted as it is. (The
  // confirming sub-step's iterations are not counted in the step's, as in _detect, which
  // returns None without them.)
  ++stats.unconfirmed;
  return Newton::CONVERGED;
}

// EventNewmarkStepper._interpolant_root: the first sign change on the Hermite interpolant
// inside [lo, hi] (theta), to 1e-9 of the bracket, at most 60 evaluations.
double EventNewmark::interpolant_root(const State &s, const State &s1, double h, double lo,
                                      const Vec &g_lo, double hi, const Vec &g_hi) {
  ip_hi_ = g_hi;
  double theta = hi;
  auto on_interpolant = [&](double th, Vec &g) {
    hermite(s, s1, h, th, qh_.data(), vh_.data());
    m_->switching(qh_.data(), vh_.data(), g.data());
    return (int)Newton::CONVERGED;
  };
  illinois(on_interpolant, [] {}, lo, g_lo, theta, ip_hi_, 1e-9 * (hi - lo), false, 0.0, 60);
  return theta;
}

// EventNewmarkStepper._locate: the first switch in (0, hi] by held sub-steps from s, each
// evaluation a sub-step of length theta h (keep_factors false); the bracket closes to
// `tol` (xtol dt / h) and hi, just past the surface, is taken: theta and the sub-step
// ending there (`sub`: the payload, in one of the scratch states or the trial's).
int EventNewmark::locate(const State &s, double h, double tol, double hi, bool have_guess,
                         double guess, double &theta, State *&sub, int &iters) {
  int spent = 0;
  State *hi_state = sub;
  State *trial = hi_state == &y_ ? &x_ : &y_;
  auto substep = [&](double th, Vec &g) {
    int it = 0;
    const int r = held_step(s, th * h, false, *trial, it);
    if (r != Newton::CONVERGED) return r;
    spent += it;
    ++stats.location_substeps;
    m_->switching(trial->q.data(), trial->v.data(), g.data());
    return (int)Newton::CONVERGED;
  };
  auto take_hi = [&] { std::swap(hi_state, trial); };
  theta = hi;
  const int r = illinois(substep, take_hi, 0.0, g0_, theta, G_hi_, tol, have_guess, guess, 100);
  if (r != Newton::CONVERGED) return r;
  sub = hi_state;
  iters = spent;
  return r;
}

// _illinois: the first sign change, against the piece's signs b0, of any switching
// function in (lo, hi], given none at lo and some at hi: Illinois (modified regula falsi)
// on each function that changed sign at hi, the smallest estimate kept; the guess (if
// inside) first; a bisection when four iterations did not halve the bracket (a jump of g,
// not a root); every trial at least tol / 2 inside. hi and G_hi end at the bracket's
// upper end; take_hi() is called whenever a trial becomes it (its payload).
template <class Eval, class Take>
int EventNewmark::illinois(Eval eval, Take take_hi, double lo, const Vec &G_lo, double &hi,
                           Vec &G_hi, double tol, bool have_guess, double guess,
                           int max_iterations) {
  W_lo_ = G_lo;
  W_hi_ = G_hi;
  widths_.assign(1, hi - lo);
  int last = 0, it = 0;
  while (hi - lo > tol && it < max_iterations) {
    ++it;
    const double mid = 0.5 * (lo + hi);
    double th;
    if (have_guess && lo < guess && guess < hi) {
      th = guess;
      have_guess = false;
    } else if (widths_.size() >= 5 && widths_.back() > 0.5 * widths_[widths_.size() - 5]) {
      th = mid;
      const double w = widths_.back();
      widths_.assign(1, w);
    } else {
      th = hi;
      for (int j = 0; j < n_sw_; ++j) {
        if ((G_hi[j] > 0.0) == (b0_[j] != 0)) continue;
        const double denom = W_hi_[j] - W_lo_[j];
        if (denom != 0.0) th = std::min(th, hi - W_hi_[j] * (hi - lo) / denom);
      }
      if (!(lo <= th && th <= hi)) th = mid;          // (NaN included)
      // At least tol/2 inside: a function exactly zero at an end (the root there) would
      // otherwise pin every estimate to that end.
      th = std::min(std::max(th, lo + 0.5 * tol), hi - 0.5 * tol);
    }
    const int r = eval(th, g_trial_);
    if (r != Newton::CONVERGED) return r;
    if (flips(g_trial_.data())) {
      hi = th;
      G_hi = g_trial_;
      take_hi();
      W_hi_ = g_trial_;
      if (last == 1)
        for (double &w : W_lo_) w = 0.5 * w;
      last = 1;
    } else {
      lo = th;
      W_lo_ = g_trial_;
      if (last == -1)
        for (double &w : W_hi_) w = 0.5 * w;
      last = -1;
    }
    widths_.push_back(hi - lo);
  }
  return Newton::CONVERGED;
}

}  // namespace gk
