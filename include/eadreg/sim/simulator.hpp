#pragma once
// The simulator's one-stop API: a sequence (scene + trajectory + sensor +
// traffic) for a seed, its frames at 10 Hz with exact poses, and realistic
// registration pairs in memory, plus the KITTI pose conventions used when a
// sequence is written to disk (tools/sim).
//
//   eadreg::sim::SimConfig cfg;            // seed 1, suburban, HDL-64E
//   auto pair = eadreg::sim::make_pair(cfg, 0, 10);
//   // pair.T_target_source maps pair.source.xyz into pair.target's frame.
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/sim/primitives.hpp"
#include "eadreg/sim/scanner.hpp"
#include "eadreg/sim/scene.hpp"
#include "eadreg/sim/sensor.hpp"
#include "eadreg/sim/trajectory.hpp"

namespace eadreg {
namespace sim {

/// Everything that defines a simulated sequence.
struct SimConfig {
  std::uint64_t seed = 1;
  SceneStyle style = SceneStyle::suburban;
  SensorKind sensor = SensorKind::hdl64e;
  /// Range of the mean driving speed (m/s), within [0, 15]. KITTI's
  /// sequence 00 drives about 7.5 m/s at its start.
  double min_speed = 5.0;
  double max_speed = 13.0;
  /// Chance that a car drives ahead in the ego lane (moves with the ego car,
  /// so it looks almost static in the sensor frame).
  double lead_vehicle_probability = 0.4;
  bool motion_distortion = false;
  /// Applies to the vehicle trajectory only (nothing hides beams of a handheld sensor).
  bool ego_occlusion = true;
  bool noise = true;
  /// Who carries the sensor. The handheld trajectory walks at a speed drawn
  /// from [min_walk_speed, max_walk_speed] (m/s, within [0, 3]) and ignores
  /// min_speed / max_speed and the lead car.
  TrajectoryKind trajectory = TrajectoryKind::vehicle;
  double min_walk_speed = 0.8;
  double max_walk_speed = 1.6;
};

/// Throws invalid_argument for an unusable configuration.
inline void validate_config(const SimConfig& c) {
  if (!(c.min_speed >= 0.0 && c.max_speed >= c.min_speed && c.max_speed <= 15.0)) {
    throw invalid_argument("sim::SimConfig: need 0 <= min_speed <= max_speed <= 15 m/s, found [" +
                           std::to_string(c.min_speed) + ", " + std::to_string(c.max_speed) + "]");
  }
  if (!(c.lead_vehicle_probability >= 0.0 && c.lead_vehicle_probability <= 1.0)) {
    throw invalid_argument("sim::SimConfig: lead_vehicle_probability must be in [0, 1]");
  }
  if (!(c.min_walk_speed >= 0.0 && c.max_walk_speed >= c.min_walk_speed && c.max_walk_speed <= 3.0)) {
    throw invalid_argument("sim::SimConfig: need 0 <= min_walk_speed <= max_walk_speed <= 3 m/s, found [" +
                           std::to_string(c.min_walk_speed) + ", " + std::to_string(c.max_walk_speed) + "]");
  }
}

/// A simulated sequence. Frame k is the sweep starting at t = k / rotation_hz.
/// Not thread-safe (the scene caches tiles); use one Simulator per thread.
class Simulator {
 public:
  static constexpr int kMaxFrames = 10000000;

  explicit Simulator(const SimConfig& config)
      : config_((validate_config(config), config)),
        scene_(config.seed, config.style),
        sensor_(sensor_model(config.sensor)),
        trajectory_(config.trajectory == TrajectoryKind::handheld
                        ? Trajectory::handheld(scene_, detail::hash_combine(config.seed, 0x7ull), config.min_walk_speed,
                                               config.max_walk_speed)
                        : Trajectory(scene_, detail::hash_combine(config.seed, 0x7ull), config.min_speed,
                                     config.max_speed, sensor_.mount_height)),
        scanner_(sensor_) {
    detail::Rng rng(detail::hash_combine(config.seed, 0x1EADull));
    lead_ = rng.chance(config.lead_vehicle_probability);
    // Indoors there is no car; a walker is not followed by one.
    if (config.style == SceneStyle::indoor || config.trajectory == TrajectoryKind::handheld) lead_ = false;
    lead_gap_ = rng.uniform(14.0, 30.0);
    lead_swing_ = rng.uniform(0.0, 5.0);
    lead_w_ = 2.0 * detail::kPi / rng.uniform(20.0, 60.0);
    lead_phase_ = rng.uniform(0.0, 2.0 * detail::kPi);
    lead_seed_ = rng.bits();
  }

  // The trajectory points into the scene member: not copyable or movable.
  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;

  const SimConfig& config() const { return config_; }
  const SensorModel& sensor() const { return sensor_; }
  Scene& scene() { return scene_; }
  const Trajectory& trajectory() const { return trajectory_; }

  /// Reference time of a frame (s).
  double frame_time(int frame) const {
    check_frame(frame, "frame_time");
    return frame / sensor_.rotation_hz;
  }
  /// Sensor pose of a frame: maps its sensor points into the world.
  Transform T_world_sensor(int frame) const { return trajectory_.T_world_sensor(frame_time(frame)); }
  /// Exact relative pose: maps points of `source_frame` into `target_frame`.
  Transform T_target_source(int source_frame, int target_frame) const {
    const Transform Tt = T_world_sensor(target_frame), Ts = T_world_sensor(source_frame);
    return rigid_inverse(Tt) * Ts;
  }
  /// Moving traffic (and the lead car) near the vehicle at time t.
  std::vector<Primitive> moving_primitives(double t) {
    std::vector<Primitive> out;
    const double x = trajectory_.road_coordinate(t);
    const double reach = sensor_.max_range + 20.0;
    scene_.moving_primitives(t, x - reach, x + reach, out);
    if (lead_) {
      const auto s_at = [&](double tt) { return trajectory_.road_coordinate(tt) + lead_gap_ + lead_swing_ * std::sin(lead_w_ * tt + lead_phase_); };
      const double s = s_at(t);
      const double vx = (s_at(t + 0.01) - s_at(t - 0.01)) / 0.02;
      detail::Rng rng(lead_seed_);
      const std::size_t first = out.size();
      scene_.add_vehicle(rng, s, scene_.layout().ego_lateral, 0.0, PointLabel::moving_vehicle, 0xFFFF0000u, out, nullptr);
      for (std::size_t i = first; i < out.size(); ++i) {
        out[i].vx = vx;
        out[i].vy = vx * scene_.road_slope_y(s);
        out[i].t_ref = t;
      }
    }
    return out;
  }
  /// Simulates one frame.
  SimulatedScan scan(int frame) {
    const double t = frame_time(frame);
    ScanOptions opt;
    opt.motion_distortion = config_.motion_distortion;
    opt.ego_occlusion = config_.ego_occlusion && config_.trajectory == TrajectoryKind::vehicle;
    opt.noise = config_.noise;
    opt.noise_seed = detail::hash_combine(detail::hash_combine(config_.seed, 0x4015Eull), static_cast<std::uint64_t>(frame));
    const std::vector<Primitive> moving = moving_primitives(t);
    const Trajectory& traj = trajectory_;
    return scanner_.scan(scene_, [&traj](double tt) { return traj.T_world_sensor(tt); }, t, moving, opt);
  }

  /// Inverse of a rigid transform.
  static Transform rigid_inverse(const Transform& T) {
    Transform inv = Transform::Identity();
    inv.topLeftCorner<3, 3>() = T.topLeftCorner<3, 3>().transpose();
    inv.topRightCorner<3, 1>() = -T.topLeftCorner<3, 3>().transpose() * T.topRightCorner<3, 1>();
    return inv;
  }

 private:
  void check_frame(int frame, const char* what) const {
    if (frame < 0 || frame > kMaxFrames) {
      throw invalid_argument(std::string("sim::Simulator::") + what + ": frame must be in [0, " +
                             std::to_string(kMaxFrames) + "], found " + std::to_string(frame));
    }
  }

  SimConfig config_;
  Scene scene_;
  SensorModel sensor_;
  Trajectory trajectory_;
  Scanner scanner_;
  bool lead_ = false;
  double lead_gap_ = 20.0, lead_swing_ = 0.0, lead_w_ = 1.0, lead_phase_ = 0.0;
  std::uint64_t lead_seed_ = 0;
};

/// A registration pair: source = frame i, target = frame j = i + gap.
struct ScanPair {
  SimulatedScan source;
  SimulatedScan target;
  int source_frame = 0;
  int target_frame = 0;
  /// Maps source sensor points into the target sensor frame (exact).
  Transform T_target_source = Transform::Identity();
};

/// Simulates frames i and i + gap of the sequence `config` (gap != 0; a
/// negative gap gives a pair whose target precedes the source).
inline ScanPair make_pair(const SimConfig& config, int source_frame, int gap = 10) {
  if (gap == 0) throw invalid_argument("sim::make_pair: gap must be non-zero");
  if (source_frame < 0 || source_frame > Simulator::kMaxFrames) {
    throw invalid_argument("sim::make_pair: source_frame must be in [0, " + std::to_string(Simulator::kMaxFrames) +
                           "], found " + std::to_string(source_frame));
  }
  const long target = static_cast<long>(source_frame) + gap;
  if (target < 0 || target > Simulator::kMaxFrames) {
    throw invalid_argument("sim::make_pair: target frame " + std::to_string(target) + " is out of range");
  }
  Simulator sim(config);
  ScanPair p;
  p.source_frame = source_frame;
  p.target_frame = static_cast<int>(target);
  p.source = sim.scan(p.source_frame);
  p.target = sim.scan(p.target_frame);
  p.T_target_source = sim.T_target_source(p.source_frame, p.target_frame);
  return p;
}

/// KITTI's velodyne-to-camera-0 calibration `Tr` of odometry sequence 00,
/// used for every simulated sequence so the same evaluation reads both.
inline Transform kitti_velo_to_cam() {
  Transform Tr = Transform::Identity();
  Tr << 4.276802385584e-04, -9.999672484946e-01, -8.084491683471e-03, -1.198459927713e-02,  //
      -7.210626507497e-03, 8.081198471645e-03, -9.999413164504e-01, -5.403984729748e-02,     //
      9.999738645903e-01, 4.859485810390e-04, -7.206933692422e-03, -2.921968648686e-01,      //
      0.0, 0.0, 0.0, 1.0;
  return Tr;
}

/// KITTI camera pose of frame k (camera-0 frame k into camera-0 frame 0):
/// P_k = Tr · T_world_velo(0)⁻¹ · T_world_velo(k) · Tr⁻¹, so that
/// T_target_source = Tr⁻¹ · P_j⁻¹ · P_i · Tr.
inline Transform kitti_camera_pose(const Transform& T_world_velo_first, const Transform& T_world_velo_k,
                                   const Transform& Tr) {
  return Tr * Simulator::rigid_inverse(T_world_velo_first) * T_world_velo_k * Tr.inverse();
}

}  // namespace sim
}  // namespace eadreg
