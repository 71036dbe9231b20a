// GEARS kernel: the nonlinear elements' force laws (elements.cpp), each built from its
// record of gk_records.h, and what they share with the rest of the kernel.
//
// Each element kind transcribes its Python class (rotor/elements.py, rotor/gear.py,
// coupling/modal_housing.py): evaluate -> forces, potential, signals, and the rank-one
// tangent terms of its discrete states (tangent -> active_slots).
#ifndef GEARS_KERNEL_ELEMENTS_H
#define GEARS_KERNEL_ELEMENTS_H

#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "gears_kernel.h"
#include "linalg.h"

namespace gk {

// Scratch the force laws share (one evaluation at a time), and what of the run they need.
struct Workspace {
  int n = 0;                 // DOFs
  bool exact = false;        // numpy's arithmetic (gk_spec.exact)
  Vec tmp;                   // n
  Vec grad;                  // the widest union of an element's rows
  Vec dense;                 // n: a union's values spread over the whole row (exact mode)
  double grad_dot_v = 0.0;   // the last GearImpact::load's d' (its grad @ v) [m/s]
};

// The spec's records (gk_records.h): each a struct gk_<record> at a byte offset, read by
// copy (the records are bytes, not typed memory).
class Records {
 public:
  explicit Records(const gk_spec &sp) : sp_(sp) {}
  int32_t kind(int32_t at) const {      // the record's first field
    check(at, sizeof(int32_t));
    int32_t k;
    std::memcpy(&k, sp_.records + at, sizeof(k));
    return k;
  }
  template <class Record>
  Record get(int32_t at) const {
    check(at, sizeof(Record));
    Record rec;
    std::memcpy(&rec, sp_.records + at, sizeof(Record));
    return rec;
  }

 private:
  void check(int32_t at, size_t size) const {
    if (at < 0 || at % 8 != 0 || (int64_t)at + (int64_t)size > sp_.records_size)
      throw Refusal("a record at byte " + std::to_string(at) + " outside the " +
                    std::to_string(sp_.records_size) + " bytes of records");
  }
  const gk_spec &sp_;
};

// What an element's build from its record uses and adds to.
struct BuildContext {
  const gk_spec &sp;
  RowTable &rows;
  std::vector<Slot> &slots;          // the Woodbury candidates (permanent terms first)
  size_t widest_union = 1;           // the widest union of an element's rows
  // A tangent term K_t += k u w^T, C_t += c u w^T of the element; its slot index.
  int32_t add_slot(const Row &u, const Row &w, double k, double c) {
    Slot s;
    s.u = u;
    s.w = w;
    s.k = k;
    s.c = c;
    slots.push_back(s);
    return (int32_t)slots.size() - 1;
  }
};

// A nonlinear element of RotorModel.nonlinear (rotor/elements.py Nonlinear).
class Element {
 public:
  virtual ~Element() = default;
  // f_c, f_n += the element's forces at (t, q, v) (Nonlinear.evaluate: f_c the part with a
  // potential); writes its discrete-state bits at bits[state_off ...].
  virtual void forces(double t, const double *q, const double *v, double *f_c, double *f_n,
                      uint8_t *bits, Workspace &ws) const = 0;
  // Its potential at q [J] (Nonlinear.potential).
  virtual double potential(const double *q) const { return 0.0; }
  // The columns its signal operation records (GK_SIG_ELEMENT), and their values at
  // (t, q, v, a) (Nonlinear.signals); returns how many it wrote.
  virtual int n_signals() const { return 0; }
  virtual int signals(double t, const double *q, const double *v, const double *a,
                      double *out, Workspace &ws) const {
    return 0;
  }
  // Its tangent slots active in the discrete state `bits` (Nonlinear.tangent), in order.
  virtual void active_slots(const uint8_t *bits, std::vector<int32_t> &out) const {}
  // forces() with its state held where mode[state_off + i] >= 0, at that value of its bit
  // (a flank 0 off or 1 on, a bearing branch 0, 1 or 2: the regime's law continued past its
  // switch, Nonlinear.evaluate_in); mode < 0: its own law. An element without discrete
  // states has only its own law.
  virtual void forces_held(double t, const double *q, const double *v, double *f_c,
                           double *f_n, uint8_t *bits, const int8_t *mode,
                           Workspace &ws) const {
    forces(t, q, v, f_c, f_n, bits, ws);
  }
  // Its switching functions at (q, v) (Nonlinear.switching): n_switching() values whose
  // signs (> 0) give its discrete state, continuous across their zeros, so that
  // newmark-events can locate a switch by their sign changes. None without discrete states.
  virtual int n_switching() const { return 0; }
  virtual void switching(const double *q, const double *v, double *out, Workspace &ws) const {}
  // Whether its state bit i (of its own) is a switch where its force jumps (Nonlinear.
  // surface): then the surface function g [m], its gradient w and the generalized force n
  // of a unit load, dense over the n DOFs, and the largest load hi [N] there.
  virtual bool surface(int i, const double *q, const double *v, double &g, double *w,
                       double *n_row, double &hi, Workspace &ws) const {
    return false;
  }

  int32_t state_bits = 0;    // how many discrete-state bits it owns
  int32_t state_off = 0;     // where they are in the state key
};

// The element whose record is at byte `at` (Refusal for an unknown kind).
std::unique_ptr<Element> make_element(const Records &records, int32_t at, BuildContext &ctx);

// A bearing's law (rotor/elements.py Bearing.axial_force) and its four signals: the forces
// on the seat [N] (axial, radial 2, radial 3) and the axial relative displacement [m].
struct BearingLaw {
  bool has_knee = false;
  double k1 = 0.0, k2 = 0.0, a = 0.0, c_a = 0.0, k_r = 0.0, c_r = 0.0;
  template <class Record>
  static BearingLaw of(const Record &rec) {     // GK_BEARING_LAW_FIELDS
    BearingLaw b;
    b.has_knee = rec.has_knee != 0;
    b.k1 = rec.k1;
    b.k2 = rec.k2;
    b.a = rec.a;
    b.c_a = rec.c_a;
    b.k_r = rec.k_r;
    b.c_r = rec.c_r;
    return b;
  }
  int signals(const Row &wa, const Row &w2, const Row &w3, const double *q, const double *v,
              double *out) const;
};

}  // namespace gk

#endif
