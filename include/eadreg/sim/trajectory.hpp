#pragma once
// The sensor's trajectory, closed form in time (any frame is computed
// directly and memory does not grow with sequence length):
// - vehicle: the ego car drives along the road in its lane with a smoothly
//   varying speed, yaw following the road, and small pitch and roll from the
//   road grade and the suspension;
// - handheld: a person walks along the road (or the indoor walking line) at
//   walking speed with regular pauses, the sensor held at chest height and
//   turning continuously about all three axes, with a look aside in some pauses.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/sim/scene.hpp"

namespace eadreg {
namespace sim {

/// Who carries the sensor.
enum class TrajectoryKind { vehicle, handheld };

/// Names used on the command line: vehicle, handheld.
inline std::string trajectory_name(TrajectoryKind kind) {
  return kind == TrajectoryKind::handheld ? "handheld" : "vehicle";
}
/// Parses a trajectory name; invalid_argument lists the accepted names.
inline TrajectoryKind parse_trajectory(const std::string& name) {
  if (name == "vehicle") return TrajectoryKind::vehicle;
  if (name == "handheld") return TrajectoryKind::handheld;
  throw invalid_argument("sim: unknown trajectory '" + name + "', expected vehicle or handheld");
}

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

  /// A handheld trajectory: walking speed (while walking) drawn from
  /// [min_speed, max_speed] m/s within [0, 3], pauses every 8-16 s, the
  /// sensor 1.1-1.6 m above the ground.
  static Trajectory handheld(const Scene& scene, std::uint64_t seed, double min_speed, double max_speed) {
    if (!(min_speed >= 0.0 && max_speed >= min_speed && max_speed <= 3.0)) {
      throw invalid_argument("sim::Trajectory::handheld: need 0 <= min_speed <= max_speed <= 3 m/s, found [" +
                             std::to_string(min_speed) + ", " + std::to_string(max_speed) + "]");
    }
    detail::Rng rng(detail::hash_combine(seed, 0x4A4D4E0ull));
    Trajectory T(scene);
    T.kind_ = TrajectoryKind::handheld;
    Handheld& h = T.hand_;
    h.seed = rng.bits();
    h.walk_speed = rng.uniform(min_speed, max_speed);
    h.period = rng.uniform(8.0, 16.0);
    h.pause = rng.uniform(1.5, 3.5);
    h.ramp = 0.6;
    h.x0 = rng.uniform(-1000.0, 1000.0);
    T.mount_height_ = rng.uniform(1.1, 1.6);
    const double deg = detail::kPi / 180.0;
    // Each angle is a slow swing plus a faster one (amplitude, period in s);
    // the walking gait adds a small oscillation at the step frequency.
    const double amp[4][2] = {{rng.uniform(10.0, 25.0), rng.uniform(3.0, 8.0)},   // yaw
                              {rng.uniform(3.0, 8.0), rng.uniform(1.5, 4.0)},     // pitch
                              {rng.uniform(3.0, 8.0), rng.uniform(1.5, 4.0)},     // roll
                              {0.2, 0.05}};                                        // lateral (m)
    for (int a = 0; a < 4; ++a) {
      for (int k = 0; k < 2; ++k) {
        h.amp[a][k] = a < 3 ? amp[a][k] * deg : amp[a][k];
        h.w[a][k] = 2.0 * detail::kPi / (k == 0 ? rng.uniform(6.0, 18.0) : rng.uniform(1.5, 5.0));
        h.phi[a][k] = rng.uniform(0.0, 2.0 * detail::kPi);
      }
    }
    h.pitch0 = rng.uniform(-5.0, 5.0) * deg;
    h.step_w = 2.0 * detail::kPi * rng.uniform(1.6, 2.0);
    h.look_probability = 0.5;
    h.look_max = 60.0 * deg;
    return T;
  }

  TrajectoryKind kind() const { return kind_; }

  /// Road coordinate (x) of the vehicle (or walker) at time t (seconds).
  double road_coordinate(double t) const {
    if (kind_ == TrajectoryKind::handheld) return hand_.x0 + walked(t);
    double x = t;
    for (int k = 0; k < 2; ++k) x += a_[k] / w_[k] * (std::cos(phi_[k]) - std::cos(w_[k] * t + phi_[k]));
    return x0_ + mean_rate_ * x;
  }
  /// Rate of the road coordinate (m/s); the speed is this divided by cos(heading).
  double road_rate(double t) const {
    if (kind_ == TrajectoryKind::handheld) return hand_.walk_speed * walk_factor(t);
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
    if (kind_ == TrajectoryKind::handheld) return scene_->layout().ego_lateral + swing(3, t);
    return scene_->layout().ego_lateral + 0.15 * std::sin(wob_w_[0] * t + wob_phi_[0]);
  }
  double mount_height() const { return mount_height_; }

  /// Pose of the sensor in the world at time t: maps sensor points to world.
  Transform T_world_sensor(double t) const {
    if (kind_ == TrajectoryKind::handheld) return handheld_pose(t);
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
    return pose(x, y, z, yaw, pitch, roll);
  }

 private:
  struct Handheld {
    std::uint64_t seed = 0;
    double walk_speed = 1.0, period = 10.0, pause = 2.0, ramp = 0.6, x0 = 0.0;
    double amp[4][2] = {}, w[4][2] = {}, phi[4][2] = {};
    double pitch0 = 0.0, step_w = 10.0, look_probability = 0.5, look_max = 1.0;
  };

  explicit Trajectory(const Scene& scene) : scene_(&scene), mount_height_(1.4) {}

  /// Sensor pose at (x, y, z) with yaw about z, then pitch about y, then roll about x.
  static Transform pose(double x, double y, double z, double yaw, double pitch, double roll) {
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
                                  .toRotationMatrix();
    Transform T = Transform::Identity();
    T.topLeftCorner<3, 3>() = R;
    T.topRightCorner<3, 1>() = Eigen::Vector3d(x, y, z);
    return T;
  }

  double swing(int a, double t) const {
    return hand_.amp[a][0] * std::sin(hand_.w[a][0] * t + hand_.phi[a][0]) +
           hand_.amp[a][1] * std::sin(hand_.w[a][1] * t + hand_.phi[a][1]);
  }
  /// Walking speed over walk_speed: 1 while walking, smoothstep ramps of
  /// `ramp` s into and out of the pause at the end of each period.
  double walk_factor(double t) const {
    const Handheld& h = hand_;
    const double tau = t - h.period * std::floor(t / h.period), walk = h.period - h.pause;
    if (tau <= walk - h.ramp) return 1.0;
    if (tau <= walk) return 1.0 - detail::smoothstep01((tau - (walk - h.ramp)) / h.ramp);
    if (tau <= h.period - h.ramp) return 0.0;
    return detail::smoothstep01((tau - (h.period - h.ramp)) / h.ramp);
  }
  /// Distance walked since t = 0: the integral of walk_factor, closed form
  /// (a smoothstep 3u^2 - 2u^3 integrates to u^3 - u^4 / 2).
  double walked(double t) const {
    const Handheld& h = hand_;
    const double k = std::floor(t / h.period), tau = t - h.period * k, walk = h.period - h.pause, r = h.ramp;
    const auto I = [](double u) { return u * u * u - 0.5 * u * u * u * u; };
    double d;
    if (tau <= walk - r) {
      d = tau;
    } else if (tau <= walk) {
      const double u = (tau - (walk - r)) / r;
      d = walk - r + r * (u - I(u));
    } else if (tau <= h.period - r) {
      d = walk - 0.5 * r;
    } else {
      d = walk - 0.5 * r + r * I((tau - (h.period - r)) / r);
    }
    return h.walk_speed * (k * walk + d);
  }
  /// Yaw of a look aside during the pause of some periods: up to ±look_max
  /// and back, sin^2-shaped over the pause.
  double look(double t) const {
    const Handheld& h = hand_;
    const double k = std::floor(t / h.period), tau = t - h.period * k, walk = h.period - h.pause;
    if (tau <= walk) return 0.0;
    detail::Rng rng(detail::hash_combine(h.seed, static_cast<std::uint64_t>(static_cast<std::int64_t>(k))));
    if (!rng.chance(h.look_probability)) return 0.0;
    const double angle = (rng.chance(0.5) ? 1.0 : -1.0) * rng.uniform(0.25, 1.0) * h.look_max;
    const double s = std::sin(detail::kPi * (tau - walk) / h.pause);
    return angle * s * s;
  }
  Transform handheld_pose(double t) const {
    const Handheld& h = hand_;
    const double s = road_coordinate(t);
    double x, y;
    scene_->road_to_world(s, lateral(t), x, y);
    const double gait = walk_factor(t);  // the gait stops during pauses
    const double yaw = scene_->road_heading(s) + swing(0, t) + look(t);
    const double pitch = h.pitch0 + swing(1, t) + gait * 0.01 * std::sin(h.step_w * t);
    const double roll = swing(2, t) + gait * 0.015 * std::sin(0.5 * h.step_w * t);
    const double z = scene_->smooth_ground(x, y) + mount_height_ + gait * 0.025 * std::sin(h.step_w * t + 1.0);
    return pose(x, y, z, yaw, pitch, roll);
  }

  const Scene* scene_;
  TrajectoryKind kind_ = TrajectoryKind::vehicle;
  Handheld hand_;
  double mount_height_;
  double mean_rate_ = 0.0, x0_ = 0.0;
  double a_[2] = {0, 0}, w_[2] = {1, 1}, phi_[2] = {0, 0};
  double wob_w_[5] = {1, 1, 1, 1, 1}, wob_phi_[5] = {0, 0, 0, 0, 0};
};

}  // namespace sim
}  // namespace eadreg
