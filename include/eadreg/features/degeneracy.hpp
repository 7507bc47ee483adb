#pragma once
// Tests on one preprocessed cloud that say, before any matching, when its
// geometry cannot constrain all six degrees of freedom (docs/robustness.md):
//   - its extent: a line (collinear) or a single plane;
//   - the spread of its surface normals: point-to-plane residuals constrain a
//     translation t only through n·t, so a direction d with E[(n·d)²] ≈ 0
//     (along a tunnel, across a flat field) is unconstrained for any matcher;
//   - its shift invariance: sparse rings give a tunnel stray normals along
//     its axis, which lift the spread to healthy values, but its structure
//     still lies on itself when shifted along the weakest direction.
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
  /// Share of the structure samples (normals within 45° of horizontal) that
  /// stay on the cloud's surfaces when shifted +-invariance_shift_m along
  /// the weakest direction, at or above which the cloud has weak_normals:
  /// tunnels measure 0.65-0.86, healthy scans at most 0.54 (docs/robustness.md). > 1 disables.
  double max_shift_invariance = 0.6;
  /// In metres of the input: the pipeline divides it by the scene scale (docs/indoor.md).
  double invariance_shift_m = 2.0;
  /// A shifted sample stays on a surface when a cloud point lies within
  /// this (m) and within invariance_plane_gate_m of the sample's plane.
  double invariance_gate_m = 0.3;
  double invariance_plane_gate_m = 0.1;
  /// Normals are estimated at about this many evenly strided points
  /// (docs/robustness.md: 512 against 1024 moves the spread by <= 16%).
  Eigen::Index normal_samples = 512;
  NormalOptions normals{};
  /// Metres per unit of the clouds, for the lengths in messages only (the
  /// pipeline's scene scale s: its clouds are the input divided by s).
  double metres_per_unit = 1.0;
};

struct CloudDegeneracy {
  Eigen::Vector3d axis_std_m = Eigen::Vector3d::Zero();  ///< standard deviation along each principal axis, largest first
  double normal_spread = 0.0;                          ///< smallest eigenvalue of E[n nᵀ]
  Eigen::Vector3d weakest_direction = Eigen::Vector3d::Zero();  ///< its eigenvector
  /// Share of the structure samples that stay on the cloud's surfaces when
  /// shifted along weakest_direction (0 when it has no structure).
  double shift_invariance = 0.0;
  bool degenerate = false;    ///< collinear or planar: no pair with it can be registered
  /// normal_spread below min_normal_spread: translation along
  /// weakest_direction may be free; only a pair can say (WeakAxisCheck).
  bool weak_normals = false;
  std::string reason;  ///< what is or may be unconstrained, when degenerate or weak_normals
};

/// Standard deviations of a cloud along its principal axes, ascending (m).
inline Eigen::Vector3d principal_stds(const Points3f& cloud) {
  if (cloud.cols() == 0) return Eigen::Vector3d::Zero();
  // One streaming pass of moments about the first point, which keeps them
  // small enough that E[d dT] - E[d] E[d]T agrees with a two-pass scatter to
  // ~1e-12 relative, in half its time (bench/README.md, speed round 13).
  const Eigen::Vector3d reference = cloud.col(0).cast<double>();
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (Eigen::Index i = 0; i < cloud.cols(); ++i) {
    const Eigen::Vector3d d = cloud.col(i).cast<double>() - reference;
    sum += d;
    scatter.noalias() += d * d.transpose();
  }
  const double n = static_cast<double>(cloud.cols());
  const Eigen::Vector3d mean = sum / n;
  const Eigen::Matrix3d covariance = scatter / n - mean * mean.transpose();
  return Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(covariance, Eigen::EigenvaluesOnly).eigenvalues().cwiseMax(0.0).cwiseSqrt();
}

namespace detail {
inline std::string fixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, value);
  return buffer;
}

/// CloudDegeneracy::shift_invariance of the normal samples (unit normals, one per sample).
inline double shift_invariance(const KdTree3f& tree, const Points3f& samples, const Points3d& normals,
                               const Eigen::Vector3d& direction, const DegeneracyOptions& options) {
  const float gate2 = static_cast<float>(options.invariance_gate_m * options.invariance_gate_m);
  const double max_structure_normal_z = std::sqrt(0.5);  // within 45° of horizontal
  Eigen::Index structure = 0, stays = 0;
  for (Eigen::Index i = 0; i < samples.cols(); ++i) {
    const Eigen::Vector3d n = normals.col(i);
    if (!(std::abs(n.z()) < max_structure_normal_z)) continue;  // ground and ceilings stay on themselves anywhere
    ++structure;
    for (double sign : {1.0, -1.0}) {
      const Eigen::Vector3d moved = samples.col(i).cast<double>() + sign * options.invariance_shift_m * direction;
      const auto found = tree.nearest_within(moved.cast<float>(), gate2);
      if (found && std::abs(n.dot(moved - tree.points().col(found->first).cast<double>())) <= options.invariance_plane_gate_m) {
        ++stays;
      }
    }
  }
  return structure > 0 ? static_cast<double>(stays) / static_cast<double>(2 * structure) : 0.0;
}
}  // namespace detail

/// Extent, normal spread and shift invariance of `tree`'s cloud (at least 3 points).
inline CloudDegeneracy check_degeneracy(const KdTree3f& tree, const DegeneracyOptions& options = {}) {
  const Points3f& points = tree.points();
  if (points.cols() < 3) {
    throw invalid_argument("check_degeneracy: expected at least 3 points, found " + std::to_string(points.cols()));
  }
  if (options.normal_samples < 1) throw invalid_argument("check_degeneracy: normal_samples must be >= 1");
  if (!(options.invariance_shift_m > 0.0 && std::isfinite(options.invariance_shift_m)) || !(options.invariance_gate_m > 0.0) ||
      !(options.invariance_plane_gate_m > 0.0)) {
    throw invalid_argument("check_degeneracy: invariance_shift_m, invariance_gate_m and invariance_plane_gate_m must be > 0");
  }
  if (!(options.max_shift_invariance >= 0.0)) throw invalid_argument("check_degeneracy: max_shift_invariance must be >= 0");
  if (!(options.metres_per_unit > 0.0 && std::isfinite(options.metres_per_unit))) {
    throw invalid_argument("check_degeneracy: metres_per_unit must be finite and > 0");
  }
  const double metres = options.metres_per_unit;
  CloudDegeneracy d;

  d.axis_std_m = principal_stds(points).reverse();
  const std::string stds = "standard deviations " + detail::fixed(metres * d.axis_std_m(0), 2) + ", " +
                           detail::fixed(metres * d.axis_std_m(1), 2) + ", " + detail::fixed(metres * d.axis_std_m(2), 2) + " m";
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
  d.shift_invariance = detail::shift_invariance(tree, samples, normals, d.weakest_direction, options);
  const Eigen::Vector3d& w = d.weakest_direction;
  const std::string along = "(" + detail::fixed(w.x(), 2) + ", " + detail::fixed(w.y(), 2) + ", " + detail::fixed(w.z(), 2) + ")";
  if (d.normal_spread < options.min_normal_spread) {
    d.weak_normals = true;
    d.reason = "has surface normals that leave translation along " + along + " unconstrained (smallest eigenvalue of E[n nT] " +
               detail::fixed(d.normal_spread, 4) + " < " + detail::fixed(options.min_normal_spread, 4) + ")";
  } else if (d.shift_invariance >= options.max_shift_invariance) {
    d.weak_normals = true;
    d.reason = "looks alike shifted " + detail::fixed(metres * options.invariance_shift_m, 1) + " m along " + along + " (" +
               detail::fixed(100.0 * d.shift_invariance, 1) + "% of its structure stays on its surfaces, >= " +
               detail::fixed(100.0 * options.max_shift_invariance, 1) + "%): translation along it may be unconstrained";
  }
  return d;
}

}  // namespace eadreg
