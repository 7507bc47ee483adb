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
#include <cstddef>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "eadreg/core/error.hpp"
#include "eadreg/core/point_traits.hpp"
#include "eadreg/core/transform.hpp"
#include "eadreg/core/types.hpp"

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

/// A rigid motion split into the angle-axis of its rotation and its
/// translation, so that shares of it (the linear interpolation deskew_scan
/// uses) cost no decomposition each.
struct LinearMotion {
  explicit LinearMotion(const Transform& T)
      : rotation(project_to_rotation(T.topLeftCorner<3, 3>())), translation(T.topRightCorner<3, 1>()) {}
  /// The share `fraction` of the motion: its rotation angle and its translation scaled.
  Transform share(double fraction) const {
    Transform part = Transform::Identity();
    part.topLeftCorner<3, 3>() = Eigen::AngleAxisd(fraction * rotation.angle(), rotation.axis()).toRotationMatrix();
    part.topRightCorner<3, 1>() = fraction * translation;
    return part;
  }
  Eigen::AngleAxisd rotation;
  Eigen::Vector3d translation;
};

inline Transform fraction_of_motion(const Transform& T, double fraction) { return LinearMotion(T).share(fraction); }

/// Moves each point of `cloud` (sensor frame; any type cloud_traits
/// supports, read in place) to the scan's reference time.
/// `T_previous_current` is the sensor's motion over one revolution, mapping
/// this scan's frame into the one a revolution earlier (for a
/// constant-velocity prior, the last relative motion). The pose at fraction
/// tau interpolates the rotation's angle and the translation linearly, which
/// for one revolution of a vehicle (< 2 m, < 5 deg) differs from the SE(3)
/// geodesic by far less than the range noise; it is tabulated for 4096
/// azimuth bins (at 10 Hz, 24 us each).
/// Writes into `out`, so that a caller deskewing scan after scan reuses one
/// buffer (fresh pages for each ~120k-point scan cost more than the deskewing).
template <class Cloud>
void deskew_scan(const Cloud& cloud, const Transform& T_previous_current, const DeskewOptions& options, Points3f& out) {
  require_rigid(T_previous_current, "deskew_scan: T_previous_current", 1e-3);
  constexpr int bins = 4096;
  const LinearMotion motion(T_previous_current);
  std::vector<Eigen::Matrix3f> R(bins);
  std::vector<Eigen::Vector3f> t(bins);
  for (int b = 0; b < bins; ++b) {
    const double azimuth = ((b + 0.5) / bins - 0.5) * 2.0 * detail::kPi;
    const Transform T = motion.share(revolution_fraction(azimuth, options.counter_clockwise));
    R[static_cast<std::size_t>(b)] = T.topLeftCorner<3, 3>().cast<float>();
    t[static_cast<std::size_t>(b)] = T.topRightCorner<3, 1>().cast<float>();
  }
  const std::size_t n = cloud_size(cloud);
  out.resize(3, static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3f p = cloud_traits<Cloud>::point(cloud, i).template cast<float>();
    if (!p.allFinite()) {
      throw invalid_argument("deskew_scan: point " + std::to_string(i) + " has a NaN or infinite coordinate");
    }
    // Float is ample for a bin 1.5 mrad wide.
    const float azimuth = std::atan2(p.y(), p.x());
    const auto b = static_cast<std::size_t>(
        std::clamp(static_cast<int>((azimuth / static_cast<float>(2.0 * detail::kPi) + 0.5f) * bins), 0, bins - 1));
    out.col(static_cast<Eigen::Index>(i)) = R[b] * p + t[b];
  }
}

template <class Cloud>
Points3f deskew_scan(const Cloud& cloud, const Transform& T_previous_current, const DeskewOptions& options = {}) {
  Points3f out;
  deskew_scan(cloud, T_previous_current, options, out);
  return out;
}

}  // namespace eadreg
