#pragma once
// The ego vehicle's trajectory: it drives along the road in its lane with a
// smoothly varying speed, yaw following the road, and small pitch and roll
// from the road grade and the suspension. Closed form in time, so any frame
// can be computed directly and memory does not grow with sequence length.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/sim/scene.hpp"

namespace eadreg {
namespace sim {

/// Closed-form ego motion on a scene's road. Sensor frame: x forward, y left, z up.
class Trajectory {
 public:
  /// The mean rate of the road coordinate is drawn from [min_speed,
  /// max_speed] (m/s, within [0, 15]) and varies smoothly inside that range;
  /// the ground speed is that rate / cos(road heading), at most 8 % more on
  /// the curviest (rural) roads. The scene must outlive the trajectory.
  Trajectory(const Scene& scene, std::uint64_t seed, double min_speed, double max_speed, double mount_height)
      : scene_(&scene), mount_height_(mount_height) {
    if (!(min_speed >= 0.0 && max_speed >= min_speed && max_speed <= 15.0)) {
      throw invalid_argument("sim::Trajectory: need 0 <= min_speed <= max_speed <= 15 m/s, found [" +
                             std::to_string(min_speed) + ", " + std::to_string(max_speed) + "]");
    }
    if (!(mount_height > 0.2 && mount_height < 10.0)) {
      throw invalid_argument("sim::Trajectory: mount_height must be in (0.2, 10) m");
    }
    detail::Rng rng(detail::hash_combine(seed, 0x7A1ECull));
    const double mean = rng.uniform(min_speed, max_speed);
    // The road coordinate x advances at u(t) = mean (1 + a1 sin + a2 sin).
    const double room = std::min({0.25 * mean, mean - min_speed, max_speed - mean});
    const double amp = room > 0.0 ? room / (mean > 0.0 ? mean : 1.0) : 0.0;
    a_[0] = amp * rng.uniform(0.55, 0.75);
    a_[1] = amp - a_[0];
    for (int k = 0; k < 2; ++k) {
      w_[k] = 2.0 * detail::kPi / (k == 0 ? rng.uniform(25.0, 60.0) : rng.uniform(8.0, 20.0));
      phi_[k] = rng.uniform(0.0, 2.0 * detail::kPi);
    }
    mean_rate_ = mean;
    x0_ = rng.uniform(-1000.0, 1000.0);
    for (int k = 0; k < 5; ++k) {
      wob_w_[k] = 2.0 * detail::kPi / rng.uniform(1.5, 9.0);
      wob_phi_[k] = rng.uniform(0.0, 2.0 * detail::kPi);
    }
  }

  /// Road coordinate (x) of the vehicle at time t (seconds).
  double road_coordinate(double t) const {
    double x = t;
    for (int k = 0; k < 2; ++k) x += a_[k] / w_[k] * (std::cos(phi_[k]) - std::cos(w_[k] * t + phi_[k]));
    return x0_ + mean_rate_ * x;
  }
  /// Rate of the road coordinate (m/s); the speed is this divided by cos(heading).
  double road_rate(double t) const {
    double u = 1.0;
    for (int k = 0; k < 2; ++k) u += a_[k] * std::sin(w_[k] * t + phi_[k]);
    return mean_rate_ * u;
  }
  /// Ground speed at time t (m/s).
  double speed(double t) const {
    const double d = scene_->road_slope_y(road_coordinate(t));
    return road_rate(t) * std::sqrt(1.0 + d * d);
  }
  /// Lateral offset of the vehicle from the road centreline at time t.
  double lateral(double t) const {
    return scene_->layout().ego_lateral + 0.15 * std::sin(wob_w_[0] * t + wob_phi_[0]);
  }
  double mount_height() const { return mount_height_; }

  /// Pose of the sensor in the world at time t: maps sensor points to world.
  Transform T_world_sensor(double t) const {
    const double s = road_coordinate(t);
    double x, y;
    scene_->road_to_world(s, lateral(t), x, y);
    const double deg = detail::kPi / 180.0;
    const double heading = scene_->road_heading(s);
    const double yaw = heading + 0.4 * deg * std::sin(wob_w_[1] * t + wob_phi_[1]);
    const double grade = scene_->along_slope(s) * std::cos(heading);  // dz per metre driven
    const double pitch = -std::atan(grade) + 0.3 * deg * std::sin(wob_w_[2] * t + wob_phi_[2]);
    const double roll = 0.3 * deg * std::sin(wob_w_[3] * t + wob_phi_[3]);
    const double z = scene_->smooth_ground(x, y) + mount_height_ + 0.01 * std::sin(wob_w_[4] * t + wob_phi_[4]);
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
                                  .toRotationMatrix();
    Transform T = Transform::Identity();
    T.topLeftCorner<3, 3>() = R;
    T.topRightCorner<3, 1>() = Eigen::Vector3d(x, y, z);
    return T;
  }

 private:
  const Scene* scene_;
  double mount_height_;
  double mean_rate_ = 0.0, x0_ = 0.0;
  double a_[2] = {0, 0}, w_[2] = {1, 1}, phi_[2] = {0, 0};
  double wob_w_[5] = {1, 1, 1, 1, 1}, wob_phi_[5] = {0, 0, 0, 0, 0};
};

}  // namespace sim
}  // namespace eadreg
