#pragma once
// Tests on one preprocessed cloud that say, before any matching, when its
// geometry cannot constrain all six degrees of freedom (docs/robustness.md):
//   - its extent: a line (collinear) or a single plane;
//   - the spread of its surface normals: point-to-plane residuals constrain a
//     translation t only through n·t, so a direction d with E[(n·d)²] ≈ 0
//     (along a tunnel, across a flat field) is unconstrained for any matcher.
// A line or a plane is degenerate for any pair. A low normal spread is only a
// suspicion: a tunnel and a sparse parking lot measure alike, so the pair
// decides (solver/weak_axis_check.hpp; docs/robustness.md).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include <Eigen/Eigenvalues>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

struct DegeneracyOptions {
  /// Square roots of the two smaller covariance eigenvalues must reach it (m);
  /// healthy scans measure >= 0.9 m, a flat field 0.003 m. 0 disables.
  double min_axis_std_m = 0.1;
  /// Smallest eigenvalue of E[n nᵀ] over the normals below which the cloud
  /// has weak_normals; a tunnel gives 0.012, KITTI 00 >= 0.16, simulated
  /// VLP-16 parking lots down to 0.0045 (docs/robustness.md). 0 disables.
  double min_normal_spread = 0.02;
  /// Normals are estimated at about this many evenly strided points
  /// (docs/robustness.md: 512 against 1024 moves the spread by <= 16%).
  Eigen::Index normal_samples = 512;
  NormalOptions normals{};
};

struct CloudDegeneracy {
  Eigen::Vector3d axis_std_m = Eigen::Vector3d::Zero();  ///< standard deviation along each principal axis, largest first
  double normal_spread = 0.0;                          ///< smallest eigenvalue of E[n nᵀ]
  Eigen::Vector3d weakest_direction = Eigen::Vector3d::Zero();  ///< its eigenvector
  bool degenerate = false;    ///< collinear or planar: no pair with it can be registered
  /// normal_spread below min_normal_spread: translation along
  /// weakest_direction may be free; only a pair can say (WeakAxisCheck).
  bool weak_normals = false;
  std::string reason;  ///< what is or may be unconstrained, when degenerate or weak_normals
};

namespace detail {
inline std::string fixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, value);
  return buffer;
}
}  // namespace detail

/// Extent and normal spread of `tree`'s cloud (at least 3 points).
inline CloudDegeneracy check_degeneracy(const KdTree3f& tree, const DegeneracyOptions& options = {}) {
  const Points3f& points = tree.points();
  if (points.cols() < 3) {
    throw invalid_argument("check_degeneracy: expected at least 3 points, found " + std::to_string(points.cols()));
  }
  if (options.normal_samples < 1) throw invalid_argument("check_degeneracy: normal_samples must be >= 1");
  CloudDegeneracy d;

  const Points3d p = points.cast<double>();
  const Points3d centred = p.colwise() - p.rowwise().mean();
  const Eigen::Matrix3d covariance = centred * centred.transpose() / static_cast<double>(p.cols());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> shape(covariance);  // ascending
  for (int k = 0; k < 3; ++k) d.axis_std_m(k) = std::sqrt(std::max(0.0, shape.eigenvalues()(2 - k)));
  const std::string stds = "standard deviations " + detail::fixed(d.axis_std_m(0), 2) + ", " + detail::fixed(d.axis_std_m(1), 2) + ", " +
                           detail::fixed(d.axis_std_m(2), 2) + " m";
  if (d.axis_std_m(1) < options.min_axis_std_m) {
    d.degenerate = true;
    d.reason = "is collinear (" + stds + "): rotation about its line and translation along it are unconstrained";
    return d;
  }
  if (d.axis_std_m(2) < options.min_axis_std_m) {
    d.degenerate = true;
    d.reason = "is planar (" + stds + "): translation in its plane and rotation about its normal are unconstrained";
    return d;
  }

  const Eigen::Index stride = std::max<Eigen::Index>(1, points.cols() / options.normal_samples);
  Points3f samples(3, (points.cols() + stride - 1) / stride);
  for (Eigen::Index i = 0; i < samples.cols(); ++i) samples.col(i) = points.col(i * stride);
  const Points3d normals = estimate_normals_at(tree, samples, options.normals).cast<double>();
  const Eigen::Matrix3d second_moment = normals * normals.transpose() / static_cast<double>(normals.cols());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> spread(second_moment);
  d.normal_spread = spread.eigenvalues()(0);
  d.weakest_direction = spread.eigenvectors().col(0);
  if (d.normal_spread < options.min_normal_spread) {
    const Eigen::Vector3d& w = d.weakest_direction;
    d.weak_normals = true;
    d.reason = "has surface normals that leave translation along (" + detail::fixed(w.x(), 2) + ", " +
               detail::fixed(w.y(), 2) + ", " + detail::fixed(w.z(), 2) +
               ") unconstrained (smallest eigenvalue of E[n nT] " + detail::fixed(d.normal_spread, 4) + " < " +
               detail::fixed(options.min_normal_spread, 4) + ")";
  }
  return d;
}

}  // namespace eadreg
