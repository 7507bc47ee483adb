#pragma once
// Pair-level test of a direction that a cloud's normals barely see
// (CloudDegeneracy::weak_normals). Not part of the paper.
//
// A low normal spread does not tell a tunnel from a sparse parking lot: both
// have few normals facing the weak direction (docs/robustness.md). What
// differs is whether anything real holds the answer along it. The answer is
// shifted by +-shift_m along the direction and briefly refined; where car
// ends or poles constrain the axis, both shifts come back to the answer. In a
// tunnel nothing pulls them back: its two scans are alike wherever the
// sensor stands, and only the ring pattern holds a shift of about a metre.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/parallel.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/sampling/stride_subset.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/solver/point_to_plane_icp.hpp"

namespace eadreg {

struct WeakAxisCheckOptions {
  bool enabled = true;
  /// The answer is shifted by +-this along each weak direction (m): beyond
  /// the ~1 m that sensor rings alone hold in a tunnel (docs/robustness.md).
  double shift_m = 2.0;
  /// A shift has come back when the refinement ends within this of the answer (m).
  double return_within_m = 0.5;
  /// The brief refinement of each shifted answer; its start gate must reach
  /// the shift for the constraining surfaces to be found.
  int refine_iterations = 10;
  int refine_source_points = 400;
  double refine_start_gate_m = 2.0;
  double refine_final_gate_m = 0.3;
  /// OpenMP threads: the shifts are refined side by side; any count gives the same result.
  int threads = 1;
  /// Metres per unit of the clouds, for the lengths in messages only (the
  /// pipeline's scene scale s: its clouds are the input divided by s).
  double metres_per_unit = 1.0;
};

/// A direction to test, with what makes it weak (said in the message).
struct WeakDirection {
  Eigen::Vector3d target_frame = Eigen::Vector3d::UnitX();  ///< unit vector in the target frame
  std::string why;  ///< e.g. "the source has surface normals that leave translation along ..."
};

struct WeakAxisCheckResult {
  bool ok = true;
  /// Largest distance between the answer and a refined shift (m); 0 when no direction was tested.
  double worst_return_m = 0.0;
  std::string message;  ///< why not ok
};

/// The named policy: see the file comment.
class WeakAxisCheck {
 public:
  WeakAxisCheckOptions options;

  WeakAxisCheck() = default;
  explicit WeakAxisCheck(WeakAxisCheckOptions o) : options(o) {}

  void validate() const {
    const WeakAxisCheckOptions& o = options;
    if (!(o.shift_m > 0.0 && std::isfinite(o.shift_m))) throw invalid_argument("WeakAxisCheckOptions: shift_m must be finite and > 0");
    if (!(o.return_within_m > 0.0 && o.return_within_m < o.shift_m)) {
      throw invalid_argument("WeakAxisCheckOptions: need 0 < return_within_m < shift_m");
    }
    if (o.refine_iterations < 1) throw invalid_argument("WeakAxisCheckOptions: refine_iterations must be >= 1");
    if (o.refine_source_points < 6) throw invalid_argument("WeakAxisCheckOptions: refine_source_points must be >= 6");
    if (!(o.refine_final_gate_m > 0.0) || o.refine_final_gate_m > o.refine_start_gate_m) {
      throw invalid_argument("WeakAxisCheckOptions: need 0 < refine_final_gate_m <= refine_start_gate_m");
    }
    if (o.threads < 1) throw invalid_argument("WeakAxisCheckOptions: threads must be >= 1");
    if (!(o.metres_per_unit > 0.0 && std::isfinite(o.metres_per_unit))) {
      throw invalid_argument("WeakAxisCheckOptions: metres_per_unit must be finite and > 0");
    }
  }

  /// Shifts T_target_source by +-shift_m along each of `directions` and
  /// refines each shift of `source` against the target (its tree and one
  /// normal per point). Not ok when a shift does not come back.
  WeakAxisCheckResult check(const Points3f& source, const Transform& T_target_source, const KdTree3f& target_tree,
                            const Points3f& target_normals, const std::vector<WeakDirection>& directions) const {
    validate();
    if (target_normals.cols() != target_tree.size()) {
      throw invalid_argument("WeakAxisCheck: " + std::to_string(target_normals.cols()) + " normals for " +
                             std::to_string(target_tree.size()) + " target points");
    }
    if (source.cols() < 6) throw invalid_argument("WeakAxisCheck: the source needs at least 6 points");
    if (!T_target_source.allFinite()) throw invalid_argument("WeakAxisCheck: the answer is not finite");
    for (const WeakDirection& w : directions) {
      const Eigen::Vector3d& d = w.target_frame;
      if (!d.allFinite() || std::abs(d.norm() - 1.0) > 1e-3) throw invalid_argument("WeakAxisCheck: directions must be unit vectors");
    }
    WeakAxisCheckResult result;
    if (!options.enabled || directions.empty()) return result;

    const Points3f sample = stride_subset(source, options.refine_source_points);
    const PointToPlaneIcp icp =
        brief_point_to_plane(options.refine_iterations, options.refine_start_gate_m, options.refine_final_gate_m);
    const std::size_t shifts = 2 * directions.size();
    std::vector<double> returned_m(shifts);
    parallel_for(options.threads, static_cast<std::ptrdiff_t>(shifts), [&](std::ptrdiff_t s) {
      const double sign = s % 2 == 0 ? 1.0 : -1.0;
      Transform shifted = T_target_source;
      shifted.topRightCorner<3, 1>() += sign * options.shift_m * directions[static_cast<std::size_t>(s / 2)].target_frame;
      const Transform refined = icp.refine(sample, target_tree, target_normals, shifted).T_target_source;
      returned_m[static_cast<std::size_t>(s)] = (refined.topRightCorner<3, 1>() - T_target_source.topRightCorner<3, 1>()).norm();
    });
    const auto worst = std::max_element(returned_m.begin(), returned_m.end());
    result.worst_return_m = *worst;
    if (result.worst_return_m > options.return_within_m) {
      result.ok = false;
      const std::size_t s = static_cast<std::size_t>(worst - returned_m.begin());
      char text[192];
      std::snprintf(text, sizeof text,
                    "; shifted %s%.1f m along it, the answer refines to %.2f m from itself and does not come back: "
                    "nothing in the scene holds it there",
                    s % 2 == 0 ? "+" : "-", options.metres_per_unit * options.shift_m,
                    options.metres_per_unit * result.worst_return_m);
      result.message = directions[s / 2].why + text;
    }
    return result;
  }
};

}  // namespace eadreg
