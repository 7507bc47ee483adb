#pragma once
// Frame-to-frame LiDAR odometry on Pipeline::register_frames: each scan is
// described once (pipeline/frame.hpp), the motion prior is the last
// relative motion (constant velocity) or none, and a frame that cannot be
// registered is a gap, never a silent identity. docs/odometry.md.
//
//   eadreg::Odometry<> odometry(pipeline);
//   for (k...) {
//     const eadreg::OdometryStep& s = odometry.add(k, scan_k);
//     if (s.has_pose) use(s.T_world_sensor);   // sensor k into sensor frame of the first scan
//   }
#include <chrono>
#include <cstddef>
#include <optional>
#include <string>
#include <utility>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/odometry/deskew.hpp"
#include "eadreg/pipeline/frame.hpp"
#include "eadreg/pipeline/pipeline.hpp"
#include "eadreg/pipeline/result.hpp"

namespace eadreg {

/// Where the guess of each registration comes from.
enum class MotionPrior {
  none,               ///< every frame takes the global path
  constant_velocity,  ///< T_{k-1,k} = T_{k-2,k-1}, after an ok registration between the two frames before
};

inline const char* to_string(MotionPrior p) { return p == MotionPrior::none ? "none" : "constant-velocity"; }

inline MotionPrior motion_prior_from_string(const std::string& text) {
  if (text == "none") return MotionPrior::none;
  if (text == "constant-velocity" || text == "cv") return MotionPrior::constant_velocity;
  throw invalid_argument("motion prior: expected 'none' or 'constant-velocity', found '" + text + "'");
}

struct OdometryOptions {
  MotionPrior prior = MotionPrior::constant_velocity;
  /// Consecutive frames that may fail to register to the last registered
  /// one; the next failure starts a new segment (below).
  int max_gap = 5;
  /// Motion compensation of each scan with the last relative motion
  /// (odometry/deskew.hpp; sensor-frame scans of a spinning LiDAR). The
  /// motion per revolution is that motion divided by the difference of the
  /// two scans' ids, so ids must count revolutions (frame numbers). Off by
  /// default: simulated scans are not distorted.
  DeskewOptions deskew;
};

/// What happened to one added scan.
struct OdometryStep {
  std::size_t id = 0;         ///< the caller's frame id
  /// False: the scan could not be registered (result.status not ok); it has
  /// no pose, and the next scan is registered to the last one that has.
  bool has_pose = false;
  /// Maps this scan's points into the frame of the first scan (valid when has_pose).
  Transform T_world_sensor = Transform::Identity();
  /// A new chain: the first scan, or the scan after more than max_gap
  /// failures. Its pose is the last known pose: the chains' relative
  /// placement is unknown, so poses of different segments are not comparable.
  bool segment_start = false;
  int segment = 0;
  bool registered = false;    ///< a registration ran (false for a segment start)
  std::size_t reference = 0;  ///< id of the scan it was registered to
  bool guessed = false;       ///< a motion prior was given
  bool deskewed = false;      ///< the scan was motion-compensated (OdometryOptions::deskew) before it was described
  RegistrationResult result;  ///< of the registration (default when !registered)
  double ms = 0.0;            ///< describe_frame + register_frames, wall time
};

template <class PipelineType = Pipeline<>>
class Odometry {
 public:
  explicit Odometry(const PipelineType& pipeline, OdometryOptions options = {})
      : pipeline_(pipeline), options_(options) {
    if (options_.max_gap < 0) throw invalid_argument("Odometry: max_gap must be >= 0");
  }

  /// Describes `cloud` once and registers it to the last scan with a pose.
  template <class Cloud>
  const OdometryStep& add(std::size_t id, const Cloud& cloud) {
    const auto start = std::chrono::steady_clock::now();
    step_ = OdometryStep{};
    step_.id = id;
    // Deskewing needs a motion, so the scans before the first registration are taken as they are.
    step_.deskewed = options_.deskew.enabled && motion_per_revolution_.has_value();
    if (step_.deskewed) deskew_scan(cloud, *motion_per_revolution_, options_.deskew, deskewed_);
    // The first scan fixes the scale (PipelineOptions::input.scale) for the run: frames registered together need one.
    Frame frame = step_.deskewed ? describe(deskewed_) : describe(cloud);
    scale_ = frame.scale();
    if (!reference_) {
      start_segment(std::move(frame), start);
      return step_;
    }
    step_.registered = true;
    step_.reference = reference_id_;
    step_.guessed = options_.prior == MotionPrior::constant_velocity && velocity_;
    step_.result = step_.guessed ? pipeline_.register_frames(frame, *reference_, *velocity_)
                                 : pipeline_.register_frames(frame, *reference_);
    if (step_.result.ok()) {
      step_.has_pose = true;
      step_.T_world_sensor = T_world_reference_ * step_.result.T_target_source;
      step_.segment = segment_;
      // The prior holds only between consecutive scans of the sequence.
      velocity_ = step_.result.T_target_source;
      // Unlike the prior, kept through failures: a vehicle's speed does not jump.
      const std::size_t revolutions = id > reference_id_ ? id - reference_id_ : 1;
      motion_per_revolution_ = fraction_of_motion(*velocity_, 1.0 / static_cast<double>(revolutions));
      T_world_reference_ = step_.T_world_sensor;
      reference_ = std::move(frame);
      reference_id_ = id;
      gap_ = 0;
    } else {
      velocity_.reset();
      if (++gap_ > options_.max_gap) {
        RegistrationResult failed = std::move(step_.result);
        ++segment_;
        start_segment(std::move(frame), start);
        step_.registered = true;
        step_.reference = reference_id_before_;
        step_.result = std::move(failed);
        return step_;
      }
      step_.segment = segment_;
    }
    step_.ms = detail::elapsed_ms(start);
    return step_;
  }

  /// A frame without a scan (missing or unreadable): no pose. As after a
  /// failed registration, the prior is dropped (the next scan is registered
  /// to the last one with a pose on the global path: the motion across the
  /// gap is unknown) and the frame counts towards max_gap.
  const OdometryStep& add_missing(std::size_t id) {
    step_ = OdometryStep{};
    step_.id = id;
    step_.segment = segment_;
    velocity_.reset();
    if (reference_) ++gap_;
    return step_;
  }

  int segments() const { return segment_ + 1; }

 private:
  void start_segment(Frame frame, std::chrono::steady_clock::time_point start) {
    reference_id_before_ = reference_id_;
    step_.has_pose = true;
    step_.segment_start = true;
    step_.segment = segment_;
    step_.T_world_sensor = T_world_reference_;
    reference_ = std::move(frame);
    reference_id_ = step_.id;
    velocity_.reset();
    gap_ = 0;
    step_.ms = detail::elapsed_ms(start);
  }

  template <class Cloud>
  Frame describe(const Cloud& cloud) const {
    return scale_ ? pipeline_.describe_frame(cloud, *scale_) : pipeline_.describe_frame(cloud);
  }

  const PipelineType& pipeline_;
  OdometryOptions options_;
  std::optional<double> scale_;
  std::optional<Frame> reference_;
  std::size_t reference_id_ = 0, reference_id_before_ = 0;
  Transform T_world_reference_ = Transform::Identity();
  std::optional<Transform> velocity_;
  std::optional<Transform> motion_per_revolution_;  ///< of the last registration, for deskewing
  Points3f deskewed_;  ///< reused from scan to scan
  int gap_ = 0;
  int segment_ = 0;
  OdometryStep step_;
};

}  // namespace eadreg
