#pragma once
// Checks of the inputs before any stage: the user's clouds of any type with
// cloud_traits (core/point_traits.hpp), a motion prior's transform, and the
// two described clouds of a pair.
#include <cstddef>
#include <string>

#include <Eigen/Core>
#include <Eigen/SVD>

#include "eadreg/core/error.hpp"
#include "eadreg/core/point_traits.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/pipeline/frame.hpp"
#include "eadreg/pipeline/options.hpp"
#include "eadreg/pipeline/result.hpp"

namespace eadreg {
namespace detail {

// A user's cloud is read twice through cloud_traits (checked_centroid, then
// shifted_points) rather than copied to double once: on a 120k-point scan
// the copy's fresh pages cost more than the arithmetic.

/// Throws invalid_argument on an empty cloud or a point that is not finite
/// in float (NaN, Inf and doubles beyond float's range alike); returns the
/// centroid in double.
template <class Cloud>
Eigen::Vector3d checked_centroid(const Cloud& cloud, const std::string& what) {
  const std::size_t n = cloud_size(cloud);
  if (n < 1) throw invalid_argument(what + ": expected at least 1 points, found 0");
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = cloud_traits<Cloud>::point(cloud, i).template cast<double>();
    if (!p.cast<float>().allFinite()) {
      throw invalid_argument(what + ": point " + std::to_string(i) + " has a NaN or infinite coordinate");
    }
    sum += p;
  }
  return sum / static_cast<double>(n);
}

/// The cloud minus `origin` (subtracted in double), in float.
template <class Cloud>
Points3f shifted_points(const Cloud& cloud, const Eigen::Vector3d& origin) {
  const std::size_t n = cloud_size(cloud);
  Points3f out(3, static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i) {
    out.col(static_cast<Eigen::Index>(i)) =
        (cloud_traits<Cloud>::point(cloud, i).template cast<double>() - origin).template cast<float>();
  }
  return out;
}

/// A guess within 1e-3 of a rigid transform (as the KITTI readers accept,
/// io/kitti_dataset.hpp), projected onto the nearest one; invalid_argument
/// otherwise.
inline Transform rigid_guess(const Transform& T, const std::string& what) {
  if (!T.allFinite()) throw invalid_argument(what + " has a NaN or infinite entry");
  const double bottom = (T.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff();
  if (!(bottom <= 1e-9)) throw invalid_argument(what + ": expected the bottom row 0 0 0 1");
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  const double off = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (!(off <= 1e-3) || R.determinant() <= 0) {
    throw invalid_argument(what + ": the left 3x3 is not a rotation (max |R^T R - I| = " + std::to_string(off) + ")");
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Transform rigid = Transform::Identity();
  rigid.topLeftCorner<3, 3>() = svd.matrixU() * svd.matrixV().transpose();
  rigid.topRightCorner<3, 1>() = T.topRightCorner<3, 1>();
  return rigid;
}

}  // namespace detail

/// The checks of two described clouds before the stages: false, with r's
/// status and message, for a pair the stages cannot register. A weak normal
/// direction is left to the pair: the dense verifier's WeakAxisCheck, or
/// flag_unchecked_weak_normals() without it.
inline bool accept_inputs(RegistrationResult& r, const CloudFeatures& src, const CloudFeatures& tgt, const InputOptions& input) {
  const auto refuse = [&r](Status status, int cloud, const std::string& why) {
    r.status = status;
    r.message = cloud < 0 ? why : std::string(cloud == 0 ? "the source " : "the target ") + why;
    return false;
  };
  for (int c = 0; c < 2; ++c) {
    const CloudFeatures& cloud = c == 0 ? src : tgt;
    if (!cloud.scene_too_small.empty()) return refuse(Status::degenerate, c, cloud.scene_too_small);
  }
  r.source_points = static_cast<int>(src.voxels);
  r.target_points = static_cast<int>(tgt.voxels);
  r.stage_times.push_back({"preprocess", src.preprocess_ms + tgt.preprocess_ms});
  const auto min_points = static_cast<Eigen::Index>(input.min_points);
  if (src.voxels < min_points || tgt.voxels < min_points) {
    return refuse(Status::too_few_points, -1,
                  "after the voxel grid the source has " + std::to_string(src.voxels) + " and the target " +
                      std::to_string(tgt.voxels) + " distinct points; at least " +
                      std::to_string(input.min_points) + " are needed");
  }
  for (int c = 0; c < 2; ++c) {
    const CloudDegeneracy& d = (c == 0 ? src : tgt).degeneracy;
    if (d.degenerate) return refuse(Status::degenerate, c, d.reason);
  }
  return true;
}

}  // namespace eadreg
