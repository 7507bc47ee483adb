#pragma once
// Support measures of an answer T_target_source against the target's
// surfaces. Not part of the paper: the default preset ranks coarse answers
// by answer_support() and checks the final one with
// weak_direction_support() (docs/result.md).
#include <cmath>

#include <Eigen/Eigenvalues>

#include "eadreg/core/error.hpp"
#include "eadreg/core/transform.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

/// The horizontal direction (unit, in the target frame) that the target's
/// normals constrain least: along the street in a straight street.
inline Eigen::Vector2d least_constrained_direction(const Points3f& target_normals) {
  Eigen::Matrix2d scatter = Eigen::Matrix2d::Zero();
  for (Eigen::Index j = 0; j < target_normals.cols(); ++j) {
    const Eigen::Vector2d n = target_normals.col(j).head<2>().cast<double>();
    scatter += n * n.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(scatter);
  return eig.eigenvectors().col(0);  // smallest eigenvalue first
}

/// (n.d)^2 of a normal against the horizontal direction d; a surface faces d
/// when its normal lies within 60 degrees of it: at least `min_facing_weight`.
inline double facing_weight(const Eigen::Vector3f& normal, const Eigen::Vector2d& d) {
  const double along = normal.head<2>().cast<double>().dot(d);
  return along * along;
}
inline constexpr double min_facing_weight = 0.25;

struct AnswerSupport {
  double structure = 0.0;       ///< on target surfaces off the ground (|n_z| < max_normal_z)
  double weak_direction = 0.0;  ///< on target surfaces facing the least constrained direction
};

/// Fractions of the `source` points that, warped by T_target_source, have a
/// target point within `gate` metres on structure (walls, poles, cars) and
/// on surfaces facing `weak_direction` (least_constrained_direction()).
/// Ground finds ground at any horizontal offset, and facades find facades at
/// any offset along a street, so these tell coarse answers apart; a thousand
/// kd-tree queries, against ~0.1 s for refining one answer.
inline AnswerSupport answer_support(const Points3f& source, const Transform& T_target_source, const KdTree3f& target_tree,
                                    const Points3f& target_normals, const Eigen::Vector2d& weak_direction, double gate,
                                    double max_normal_z = 0.7) {
  if (target_normals.cols() != target_tree.size()) {
    throw invalid_argument("answer_support: one normal per target point is needed");
  }
  AnswerSupport support;
  if (source.cols() == 0) return support;
  const Points3f warped = transform_points(T_target_source, source);
  const float gate2 = static_cast<float>(gate * gate);
  Eigen::Index structure = 0, along = 0;
  for (Eigen::Index i = 0; i < warped.cols(); ++i) {
    const auto found = target_tree.nearest_within(warped.col(i), gate2);
    if (!found) continue;
    const Eigen::Vector3f n = target_normals.col(found->first);
    if (!has_plane(n)) continue;  // no structure, faces nothing
    if (std::abs(n.z()) < max_normal_z) ++structure;
    if (facing_weight(n, weak_direction) >= min_facing_weight) ++along;
  }
  const auto total = static_cast<double>(source.cols());
  support.structure = static_cast<double>(structure) / total;
  support.weak_direction = static_cast<double>(along) / total;
  return support;
}

/// Support along the scene's least constrained horizontal direction
/// (`weak_direction`, least_constrained_direction() of `target_normals`),
/// seen from the target: of the target points whose normal faces it (weight
/// (n.d)^2), the weighted fraction with a warped source point within `gate`
/// metres. In a straight street the facades fix everything but the shift
/// along the street; an answer off along it keeps its walls on walls (high
/// structure_ratio) and loses only the few surfaces facing along the street
/// (poles, car ends, cross streets), which this counts. The target points
/// are carried into the source frame and looked up in the source's own tree
/// (distances are the same), so no tree of the warped source is built.
inline double weak_direction_support(const KdTree3f& source_tree, const Transform& T_target_source, const Points3f& target,
                                     const Points3f& target_normals, const Eigen::Vector2d& weak_direction,
                                     double gate) {
  if (target_normals.cols() != target.cols()) {
    throw invalid_argument("weak_direction_support: one normal per target point is needed");
  }
  const Transform T_source_target = inverse_rigid(T_target_source);
  const Eigen::Matrix3d R = T_source_target.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = T_source_target.topRightCorner<3, 1>();
  const float gate2 = static_cast<float>(gate * gate);
  double supported = 0.0, total = 0.0;
  for (Eigen::Index j = 0; j < target.cols(); ++j) {
    const double w = facing_weight(target_normals.col(j), weak_direction);
    if (w < min_facing_weight) continue;
    total += w;
    const Eigen::Vector3f q = (R * target.col(j).cast<double>() + t).cast<float>();
    if (source_tree.nearest_within(q, gate2)) supported += w;
  }
  return total > 0.0 ? supported / total : 0.0;
}

}  // namespace eadreg
