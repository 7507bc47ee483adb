#pragma once
// Wall times of the pipeline's stages (RegistrationResult::stage_times), on
// the monotonic clock.
#include <chrono>
#include <vector>

#include "eadreg/pipeline/result.hpp"

namespace eadreg {

namespace detail {
/// Milliseconds since `start` on the monotonic clock.
inline double elapsed_ms(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}
}  // namespace detail

/// Adds the wall time of its scope to `total_ms`, so that the stages of
/// every coarse K and answer tried add up.
class StageTimer {
 public:
  explicit StageTimer(double& total_ms) : total_ms_(total_ms) {}
  StageTimer(const StageTimer&) = delete;
  StageTimer& operator=(const StageTimer&) = delete;
  ~StageTimer() { total_ms_ += detail::elapsed_ms(start_); }

 private:
  double& total_ms_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

/// The stages that run once per coarse answer tried, summed over all of them.
struct StageTimes {
  double heading_ms = 0.0;  ///< the yaw profiles, and describing a turned source
  double gmm_ms = 0.0;
  double coarse_ms = 0.0;
  double fine_ms = 0.0;
  double dense_ms = 0.0;  ///< the dense refinement and its check, or the superpoint verifier without it

  /// Appends them in pipeline order; the last is "dense_refine", or "verify"
  /// without the dense refinement.
  void append_to(std::vector<StageTime>& stage_times, bool dense_refinement) const {
    stage_times.push_back({"heading", heading_ms});
    stage_times.push_back({"gmm_filter", gmm_ms});
    stage_times.push_back({"coarse", coarse_ms});
    stage_times.push_back({"fine", fine_ms});
    stage_times.push_back({dense_refinement ? "dense_refine" : "verify", dense_ms});
  }
};

}  // namespace eadreg
