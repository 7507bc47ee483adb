#pragma once
// Common data types. Points are stored one per column (3xN), which keeps each
// point contiguous and lets Eigen apply a transform to a whole cloud at once.
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace eadreg {

/// 3xN float cloud, one point per column.
using Points3f = Eigen::Matrix<float, 3, Eigen::Dynamic>;
/// 3xN double cloud, one point per column.
using Points3d = Eigen::Matrix<double, 3, Eigen::Dynamic>;
/// DxN descriptors, one descriptor per column.
using Descriptors = Eigen::MatrixXf;
/// Rigid transform as a 4x4 homogeneous matrix in double precision.
using Transform = Eigen::Matrix4d;

/// Whether a target normal of the dense refinement names a plane: a zero
/// normal means the target's neighbourhood is a line and has none
/// (features/voxel_normals.hpp); the ICP and the checks then skip it.
inline bool has_plane(const Eigen::Vector3f& normal) { return normal.squaredNorm() > 0.0f; }

/// Applies T (4x4) to every column of a float cloud.
inline Points3f transform_points(const Transform& T, const Points3f& points) {
  const Eigen::Matrix3f R = T.topLeftCorner<3, 3>().cast<float>();
  const Eigen::Vector3f t = T.topRightCorner<3, 1>().cast<float>();
  return (R * points).colwise() + t;
}

}  // namespace eadreg
