#pragma once
/// \file lie.hpp
/// The Lie groups (SO3, SE3, Sim3) and conversions between Jacobian conventions.
#include "rayslam/lie/se3.hpp"
#include "rayslam/lie/sim3.hpp"
#include "rayslam/lie/so3.hpp"

namespace rayslam {
namespace lie {

/// Converts a left-perturbation Jacobian J (this library's convention) of out = f(in) into the right-perturbation one
/// (manif's convention, in ← in·Exp(δ)): J^R = Adj(out)⁻¹ · J · Adj(in).
template <class GOut, class GIn, class Jac>
RAYSLAM_HD inline Jac right_from_left_jacobian(const GOut& out, const GIn& in, const Jac& J) {
  return out.inverse().Adj() * J * in.Adj();
}

/// The inverse conversion: J = Adj(out) · J^R · Adj(in)⁻¹.
template <class GOut, class GIn, class Jac>
RAYSLAM_HD inline Jac left_from_right_jacobian(const GOut& out, const GIn& in, const Jac& J_right) {
  return out.Adj() * J_right * in.inverse().Adj();
}

}  // namespace lie
}  // namespace rayslam
