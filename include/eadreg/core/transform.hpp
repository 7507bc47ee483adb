#pragma once
// Rigid-transform helpers on eadreg::Transform (4x4 double): build from R and
// t, invert, project a near-rotation onto SO(3), draw a random transform from
// a seed, measure a rotation angle, the cross-product matrix, and apply a
// transform to a double cloud (the float version, transform_points(const
// Transform&, const Points3f&), lives in core/types.hpp).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <string>

#include <Eigen/SVD>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"

namespace eadreg {

namespace detail {
inline constexpr double kPi = 3.14159265358979323846;
inline double radians_to_degrees(double radians) { return radians * (180.0 / kPi); }
inline double degrees_to_radians(double degrees) { return degrees * (kPi / 180.0); }
}  // namespace detail

/// True when R is orthonormal with determinant +1, to within `tolerance`
/// (max-abs entry of RᵀR − I and |det R − 1|).
inline bool is_rotation(const Eigen::Matrix3d& R, double tolerance = 1e-6) {
  if (!R.allFinite()) return false;
  const double orthonormality = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  return orthonormality <= tolerance && std::abs(R.determinant() - 1.0) <= tolerance;
}

/// True when T is finite, its bottom row is [0 0 0 1] and its top-left block
/// is a rotation to within `tolerance`.
inline bool is_rigid(const Transform& T, double tolerance = 1e-6) {
  if (!T.allFinite()) return false;
  const Eigen::RowVector4d bottom(0.0, 0.0, 0.0, 1.0);
  if ((T.row(3) - bottom).cwiseAbs().maxCoeff() > 0.0) return false;
  return is_rotation(T.topLeftCorner<3, 3>(), tolerance);
}

/// Throws invalid_argument naming `what` unless T is a rigid transform.
inline void require_rigid(const Transform& T, const std::string& what, double tolerance = 1e-6) {
  if (!T.allFinite()) throw invalid_argument(what + ": transform has a NaN or infinite entry");
  if (!is_rigid(T, tolerance)) {
    throw invalid_argument(what + ": transform is not rigid (bottom row must be [0 0 0 1] and the "
                                  "top-left 3x3 block a rotation; use project_to_rotation first)");
  }
}

/// The closest rotation to M in the Frobenius norm: U·diag(1,1,det(UVᵀ))·Vᵀ
/// from M = U S Vᵀ (the same reflection fix as the solver, eq. 9).
inline Eigen::Matrix3d project_to_rotation(const Eigen::Matrix3d& M) {
  if (!M.allFinite()) throw invalid_argument("project_to_rotation: matrix has a NaN or infinite entry");
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Vector3d signs(1.0, 1.0, (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0);
  return svd.matrixU() * signs.asDiagonal() * svd.matrixV().transpose();
}

/// T = [R t; 0 1]. R must be a rotation to within `tolerance` (see
/// is_rotation); project a noisy one with project_to_rotation first.
inline Transform make_transform(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, double tolerance = 1e-6) {
  if (!R.allFinite() || !t.allFinite()) throw invalid_argument("make_transform: R or t has a NaN or infinite entry");
  if (!is_rotation(R, tolerance)) {
    throw invalid_argument("make_transform: R is not a rotation (R^T R must be I and det R = +1 to within " +
                           std::to_string(tolerance) + "); use project_to_rotation first");
  }
  Transform T = Transform::Identity();
  T.topLeftCorner<3, 3>() = R;
  T.topRightCorner<3, 1>() = t;
  return T;
}

/// Inverse of a rigid transform, [Rᵀ −Rᵀt; 0 1]: inverse(T_target_source)
/// is T_source_target.
inline Transform inverse_rigid(const Transform& T) {
  require_rigid(T, "inverse_rigid");
  const Eigen::Matrix3d Rt = T.topLeftCorner<3, 3>().transpose();
  Transform inv = Transform::Identity();
  inv.topLeftCorner<3, 3>() = Rt;
  inv.topRightCorner<3, 1>() = -Rt * T.topRightCorner<3, 1>();
  return inv;
}

/// Rotation angle of R in degrees, in [0, 180]. Uses atan2 of the sine and
/// cosine parts, which stays accurate for tiny angles where arccos does not.
/// (RRE in core/metrics.hpp keeps HRegNet's arccos form on purpose.)
inline double rotation_angle_deg(const Eigen::Matrix3d& R) {
  if (!R.allFinite()) throw invalid_argument("rotation_angle_deg: matrix has a NaN or infinite entry");
  const double cos_part = 0.5 * (R.trace() - 1.0);
  const Eigen::Vector3d axis_sin(R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1));
  return detail::radians_to_degrees(std::atan2(0.5 * axis_sin.norm(), cos_part));
}

/// A random rigid transform: rotation about a uniformly random axis by an
/// angle uniform in [0, max_rotation_deg], translation in a uniformly random
/// direction with length uniform in [0, max_translation]. Deterministic for a
/// given generator state.
inline Transform random_rigid_transform(std::mt19937_64& rng, double max_rotation_deg, double max_translation) {
  if (!std::isfinite(max_rotation_deg) || max_rotation_deg < 0.0 || max_rotation_deg > 180.0) {
    throw invalid_argument("random_rigid_transform: max_rotation_deg must be in [0, 180], found " +
                           std::to_string(max_rotation_deg));
  }
  if (!std::isfinite(max_translation) || max_translation < 0.0) {
    throw invalid_argument("random_rigid_transform: max_translation must be finite and >= 0, found " +
                           std::to_string(max_translation));
  }
  std::normal_distribution<double> gaussian(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  // A normalised Gaussian vector is uniform on the sphere; redraw the
  // (practically impossible) near-zero vector.
  const auto random_direction = [&]() {
    Eigen::Vector3d v;
    do {
      v = Eigen::Vector3d(gaussian(rng), gaussian(rng), gaussian(rng));
    } while (v.norm() < 1e-9);
    return Eigen::Vector3d(v.normalized());
  };
  const Eigen::Vector3d axis = random_direction();
  const double angle = detail::degrees_to_radians(max_rotation_deg) * unit(rng);
  const Eigen::Vector3d direction = random_direction();
  const double length = max_translation * unit(rng);
  Transform T = Transform::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(angle, axis).toRotationMatrix();
  T.topRightCorner<3, 1>() = length * direction;
  return T;
}

/// Same, from a seed.
inline Transform random_rigid_transform(std::uint64_t seed, double max_rotation_deg, double max_translation) {
  std::mt19937_64 rng(seed);
  return random_rigid_transform(rng, max_rotation_deg, max_translation);
}

/// The cross-product matrix [v]x: skew(v) * w = v x w.
inline Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d S;
  S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return S;
}

/// Applies T (4x4) to every column of a double cloud.
inline Points3d transform_points(const Transform& T, const Points3d& points) {
  return (T.topLeftCorner<3, 3>() * points).colwise() + T.topRightCorner<3, 1>();
}

}  // namespace eadreg
