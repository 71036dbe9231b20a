// GEARS kernel: the serialised model (model.cpp) and a state of it. RotorModel's part of
// the time loop: M, C, K, the nonlinear elements in their order (RotorModel.forces,
// .potential), the rank-one terms the linear solver adds to K_eff, and the DOF groups of
// the convergence test.
#ifndef GEARS_KERNEL_MODEL_H
#define GEARS_KERNEL_MODEL_H

#include <cstdint>
#include <memory>
#include <vector>

#include "elements.h"
#include "gears_kernel.h"
#include "linalg.h"

namespace gk {

// One state of the run (rotor/integrators/base.py State).
struct State {
  double t = 0.0;            // [s]
  Vec q, v, a, fn;           // DOFs, their rates, f_n of the step that made the state
  Vec fc;                    // and its f_c (generalized-alpha's F0 of the next step)
  Vec Cv, Kq;                // C v and K q, kept from the step's last residual for the audit
  std::vector<uint8_t> bits; // the elements' discrete states there (State.states)
  void resize(int n) {
    q.assign(n, 0.0); v.assign(n, 0.0); a.assign(n, 0.0); fn.assign(n, 0.0);
    fc.assign(n, 0.0); Cv.assign(n, 0.0); Kq.assign(n, 0.0);
  }
};

class Model {
 public:
  // From the spec (which must outlive the model); throws Refusal.
  void build(const gk_spec &sp);

  // f_c, f_n at (t, q, v) (RotorModel.forces); writes the discrete-state bits.
  void forces(double t, const double *q, const double *v, double *f_c, double *f_n,
              uint8_t *bits);
  // forces() with the elements' states held where mode[bit] >= 0 (Element::forces_held)
  void forces_held(double t, const double *q, const double *v, double *f_c, double *f_n,
                   uint8_t *bits, const int8_t *mode);
  // M a, C v, K q (the residual's C and K: see gk_spec.rs_*)
  void linear_terms(const double *a, const double *v, const double *q, double *Ma, double *Cv,
                    double *Kq);
  // M a alone (numpy's M @ a in the exact mode)
  void mass_term(const double *a, double *Ma) const;
  // 0.5 q K q + the nonlinear potentials (RotorModel.potential) [J]; Kq = K q
  double potential(const double *q, const double *Kq);
  // Kinetic plus potential energy of s [J] (EnergyAudit's E)
  double energy(const State &s);
  // The tangent slots active in the discrete state `bits`, in the Python tangent order.
  void active_slots(const uint8_t *bits, std::vector<int32_t> &out) const;
  // All switching functions at (q, v), element after element (EventNewmarkStepper.
  // switching): n_switching values.
  void switching(const double *q, const double *v, double *out);
  int32_t n_switching = 0;

  const gk_spec &spec() const { return *sp_; }
  int n = 0;                        // DOFs
  bool exact = false;               // numpy's arithmetic (gk_spec.exact)
  Csr M, CK;                        // M's pattern; C's and K's (whole matrices)
  std::vector<double> absM, absC, absK;   // |M|, |C|, |K| on those patterns
  RowTable rows;
  std::vector<std::unique_ptr<Element>> elements;   // RotorModel.nonlinear's order
  std::vector<Slot> slots;          // Woodbury candidates: permanent terms, tangent slots
  int32_t n_perm = 0;               // the permanent terms (housed bearings), solver 1
  int32_t n_state_bits = 0;         // the discrete state's size
  int32_t n_groups = 0;             // DOF groups of the convergence test
  std::vector<std::vector<int32_t>> group_rows;   // the DOFs of each
  Workspace ws;                     // the elements' scratch
  std::vector<int32_t> bit_owner;   // the element (index) owning each discrete-state bit

 private:
  void build_matrices();
  void build_elements();
  const gk_spec *sp_ = nullptr;
  Csr3 MCK_;                        // M and the residual's C, K on one pattern
  Vec half_v_, Mv_;                 // energy()'s scratch (exact mode)
};

}  // namespace gk

#endif
