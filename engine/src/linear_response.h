// The pieces of the linear response (granrheo/engine/linear_response.h) that the tests check
// one by one: the contacts of a static packing, and the stiffness terms of the paper's
// contact law at rest. docs/engine.md "Linear response" derives them.
#pragma once

#include <Eigen/SparseCore>
#include <vector>

#include "contact_law.h"
#include "granrheo/engine/packing.h"

namespace granrheo::engine::detail {

// One contact of a static packing at gamma = 0: particles i < j, r_ij = r_i - r_j (minimum
// image) and the stored tangential displacement u_t.
struct StaticContact {
  int i = 0;
  int j = 0;
  double dx = 0.0;
  double dy = 0.0;
  double ut = 0.0;
};

// Every pair with r_ij < d_ij in the packing's box at gamma = 0 (u_t left 0), i < j.
std::vector<StaticContact> find_contacts(const Packing& packing);

// Degrees of freedom: (x_i, y_i, theta_i) at 3 i .. 3 i + 2 when the law is frictional,
// (x_i, y_i) at 2 i, 2 i + 1 otherwise (mu = 0: no tangential springs, no rotations).
inline int dofs_per_particle(const ContactCoefficients& c) { return c.frictional() ? 3 : 2; }

// The derivatives of the generalised forces Q (forces and torques) and of SPEC.md's shear
// stress sigma under the paper's rule at rest: a contact with |kt u_t| < mu F_el sticks, u_t
// advancing by the relative tangential displacement of the contact point; one at or past the
// Coulomb limit slides, F_t = mu F_el sgn(-kt u_t) with u_t frozen:
//   stiffness       K = -dQ/dq (not symmetric where contacts carry tangential force)
//   force_gamma     dQ/dgamma (affine shear x_i += gamma y_i, Lees-Edwards offset with it)
//   stress_q        dsigma/dq
//   stress_gamma    dsigma/dgamma at fixed non-affine coordinates
// and the state itself: Q (the elastic forces; u_t as given), sigma and the pressure.
struct StiffnessTerms {
  Eigen::SparseMatrix<double> stiffness;
  Eigen::VectorXd force_gamma;
  Eigen::VectorXd stress_q;
  double stress_gamma = 0.0;
  Eigen::VectorXd forces;
  double stress = 0.0;
  double pressure = 0.0;
  int64_t sliding_contacts = 0;
};

// REQUIRES: every contact's |r_ij| > 0 and < d_ij; coefficients.law == kPaper.
StiffnessTerms stiffness_terms(const ContactCoefficients& coefficients, double box_length,
                               const std::vector<double>& diameters,
                               const std::vector<StaticContact>& contacts);

}  // namespace granrheo::engine::detail
