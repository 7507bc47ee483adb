#pragma once
// The vertical-angle correction of KITTI's recorded HDL-64E scans. The
// published scans carry an intrinsic calibration error: every beam points
// about 0.205 degrees lower than the coordinates say, so flat ground comes out
// as a shallow cone around the sensor. Frame-to-frame registration of such
// cones drifts (docs/odometry.md: 1.01% -> 0.66% end-point drift on KITTI 00
// frames 0-100); LiDAR odometry systems (CT-ICP, KISS-ICP) raise each point
// by that angle before registering. It is a fact about that dataset's
// sensor, not about the method: never apply it to other scans (the
// simulator's, in the KITTI layout, included).
#include <cmath>
#include <string>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"

namespace eadreg::io {

/// The elevation offset of KITTI's HDL-64E beams, degrees.
constexpr double kitti_vertical_angle_offset_deg = 0.205;

/// Raises every point of a scan in its sensor frame (z up, sensor at the
/// origin) by `degrees` of elevation: a rotation about the horizontal axis
/// perpendicular to the point's azimuth, which keeps its range and azimuth.
/// Points on the z axis have no azimuth and stay. |degrees| <= 10.
inline void correct_vertical_angle(Points3f& xyz, double degrees = kitti_vertical_angle_offset_deg) {
  if (!std::isfinite(degrees) || std::abs(degrees) > 10.0) {
    throw invalid_argument("correct_vertical_angle: expected |degrees| <= 10, found " + std::to_string(degrees));
  }
  const double angle = degrees * EIGEN_PI / 180.0;
  const double c = std::cos(angle), s = std::sin(angle);
  for (Eigen::Index i = 0; i < xyz.cols(); ++i) {
    const Eigen::Vector3d p = xyz.col(i).cast<double>();
    const double horizontal = std::hypot(p.x(), p.y());
    if (!(horizontal > 0.0)) continue;
    // In the plane of the point and z: (horizontal, z) turned by +angle.
    const double new_horizontal = horizontal * c - p.z() * s;
    const double new_z = horizontal * s + p.z() * c;
    const double scale = new_horizontal / horizontal;
    xyz.col(i) = Eigen::Vector3d(p.x() * scale, p.y() * scale, new_z).cast<float>();
  }
}

}  // namespace eadreg::io
