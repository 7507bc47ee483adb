#pragma once
// Sources turned about their sensor origin: the training dumps' augmentation
// (dump --augment-yaw) and the heading protocol of eval (--turn-yaw).
#include <cstdint>
#include <random>
#include <vector>

#include <Eigen/Geometry>

#include <eadreg/core/transform.hpp>
#include <eadreg/core/types.hpp>

#include "args.hpp"

namespace eadreg::cli {

/// Rotation about the sensor origin: yaw uniform in [-yaw, yaw], roll and
/// pitch uniform in [-tilt, tilt] (degrees).
inline Eigen::Matrix3d random_sensor_rotation(std::mt19937_64& rng, double yaw_deg, double tilt_deg) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double d2r = eadreg::detail::kPi / 180.0;
  const double yaw = u(rng) * yaw_deg * d2r, roll = u(rng) * tilt_deg * d2r, pitch = u(rng) * tilt_deg * d2r;
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

/// `eval --turn-yaw DEG [--turn-tilt DEG] [--turn-seed S]`: each source scan
/// turned by its own random_sensor_rotation (one draw per pair, in order,
/// from the seed), and its ground truth with it.
class SourceTurns {
 public:
  explicit SourceTurns(const Args& args)
      : yaw_deg_(args.real("turn-yaw", 0.0, 0.0, 180.0)),
        tilt_deg_(args.real("turn-tilt", 0.0, 0.0, 90.0)),
        rng_(static_cast<std::uint64_t>(args.integer("turn-seed", 0, 0, 1LL << 62))) {}

  bool active() const { return yaw_deg_ > 0.0 || tilt_deg_ > 0.0; }

  /// The next pair's turn of the source, R (source points p become R p).
  Transform next() {
    Transform turn = Transform::Identity();
    turn.topLeftCorner<3, 3>() = random_sensor_rotation(rng_, yaw_deg_, tilt_deg_);
    return turn;
  }

  /// The turns of the jobs' sources, and each pair's ground truth turned with its source.
  template <class Job>
  std::vector<Transform> turn_all(std::vector<Job>& jobs) {
    std::vector<Transform> turns(jobs.size(), Transform::Identity());
    if (!active()) return turns;
    for (std::size_t i = 0; i < jobs.size(); ++i) {
      turns[i] = next();
      jobs[i].T_target_source = jobs[i].T_target_source * turns[i].transpose();
    }
    return turns;
  }

  /// A source scan turned by `turn`.
  static void turn_points(const Transform& turn, Points3f& source) {
    source = turn.topLeftCorner<3, 3>().cast<float>() * source;
  }

 private:
  double yaw_deg_, tilt_deg_;
  std::mt19937_64 rng_;
};

}  // namespace eadreg::cli
