#pragma once
// Motion compensation of a spinning LiDAR's scan (docs/odometry.md). A scan
// is measured over one revolution while the sensor moves, so a straight wall
// comes out bent and the registration of consecutive scans inherits a bias
// that the odometry accumulates. With a constant velocity, each point is
// moved to where it would have been measured at the scan's reference time,
// when the beam faces forward (+x): the point measured a fraction tau of a
// revolution after that time is mapped by the pose the sensor had then.
//
// The points must be in the sensor frame (origin at the sensor, x forward,
// y left, z up), as a raw scan is.
#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Geometry>

#include "eadreg/core/transform.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"

namespace eadreg {

struct DeskewOptions {
  bool enabled = false;
  /// The spin seen from above. KITTI's HDL-64E turns counter-clockwise
  /// (forward, then left): measured on KITTI 00, the other direction doubles
  /// the odometry's drift instead of halving it (docs/odometry.md).
  bool counter_clockwise = true;
};

/// Fraction of a revolution from the forward direction to the moment the
/// beam points at azimuth `azimuth_rad` (atan2(y, x)), in [-0.5, 0.5].
inline double revolution_fraction(double azimuth_rad, bool counter_clockwise) {
  return (counter_clockwise ? azimuth_rad : -azimuth_rad) / (2.0 * detail::kPi);
}

/// The share `fraction` of the motion T: its rotation angle and its
/// translation scaled (the linear interpolation deskew_scan uses).
inline Transform fraction_of_motion(const Transform& T, double fraction) {
  const Eigen::AngleAxisd rotation(project_to_rotation(T.topLeftCorner<3, 3>()));
  Transform part = Transform::Identity();
  part.topLeftCorner<3, 3>() = Eigen::AngleAxisd(fraction * rotation.angle(), rotation.axis()).toRotationMatrix();
  part.topRightCorner<3, 1>() = fraction * T.topRightCorner<3, 1>();
  return part;
}

/// Moves each point of `points` (sensor frame) to the scan's reference time.
/// `T_previous_current` is the sensor's motion over one revolution, mapping
/// this scan's frame into the one a revolution earlier (for a
/// constant-velocity prior, the last relative motion). The pose at fraction
/// tau interpolates the rotation's angle and the translation linearly, which
/// for one revolution of a vehicle (< 2 m, < 5 deg) differs from the SE(3)
/// geodesic by far less than the range noise; it is tabulated for 4096
/// azimuth bins (at 10 Hz, 24 us each).
/// Writes into `out`, so that a caller deskewing scan after scan reuses one
/// buffer (fresh pages for each ~120k-point scan cost more than the deskewing).
inline void deskew_scan(const Points3f& points, const Transform& T_previous_current, const DeskewOptions& options,
                        Points3f& out) {
  require_finite_cloud(points, 0, "deskew_scan");
  require_rigid(T_previous_current, "deskew_scan: T_previous_current", 1e-3);
  constexpr int bins = 4096;
  std::vector<Eigen::Matrix3f> R(bins);
  std::vector<Eigen::Vector3f> t(bins);
  for (int b = 0; b < bins; ++b) {
    const double azimuth = ((b + 0.5) / bins - 0.5) * 2.0 * detail::kPi;
    const Transform T = fraction_of_motion(T_previous_current, revolution_fraction(azimuth, options.counter_clockwise));
    R[static_cast<std::size_t>(b)] = T.topLeftCorner<3, 3>().cast<float>();
    t[static_cast<std::size_t>(b)] = T.topRightCorner<3, 1>().cast<float>();
  }
  out.resize(3, points.cols());
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const double azimuth = std::atan2(static_cast<double>(points(1, i)), static_cast<double>(points(0, i)));
    const int b = std::clamp(static_cast<int>((azimuth / (2.0 * detail::kPi) + 0.5) * bins), 0, bins - 1);
    out.col(i) = R[static_cast<std::size_t>(b)] * points.col(i) + t[static_cast<std::size_t>(b)];
  }
}

inline Points3f deskew_scan(const Points3f& points, const Transform& T_previous_current, const DeskewOptions& options = {}) {
  Points3f out;
  deskew_scan(points, T_previous_current, options, out);
  return out;
}

}  // namespace eadreg
