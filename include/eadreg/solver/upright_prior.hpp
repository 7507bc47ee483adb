#pragma once
// The upright prior on coarse answers: a scanner stays upright between two
// scans, so an answer that turns the source's vertical (its z axis, as the
// ground mask assumes) far from the target's is a symmetric impostor. In
// rooms the floor matches the ceiling and an upside-down answer can pass
// every support check (docs/indoor.md). Not part of the paper.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/transform.hpp"
#include "eadreg/core/types.hpp"

namespace eadreg {

struct UprightPriorOptions {
  /// Largest tilt of an answer (degrees between the source's z axis carried
  /// into the target frame and the target's z axis); 180 keeps every answer.
  double max_tilt_deg = 90.0;
};

/// The angle (degrees) by which T_target_source tilts the z axis.
inline double tilt_deg(const Transform& T_target_source) {
  const double cosine = std::clamp(T_target_source(2, 2), -1.0, 1.0);  // z of R e_z
  return detail::radians_to_degrees(std::acos(cosine));
}

/// invalid_argument, naming `what`, unless 0 <= max_tilt_deg <= 180.
inline void require_valid(const UprightPriorOptions& options, const std::string& what) {
  if (!(options.max_tilt_deg >= 0.0 && options.max_tilt_deg <= 180.0)) {
    throw invalid_argument(what + ".max_tilt_deg must be in [0, 180], found " + std::to_string(options.max_tilt_deg));
  }
}

/// The answers within the prior, in their order.
inline std::vector<Transform> upright_answers(const std::vector<Transform>& answers, const UprightPriorOptions& options) {
  require_valid(options, "UprightPriorOptions");
  std::vector<Transform> kept;
  for (const Transform& T : answers) {
    if (options.max_tilt_deg >= 180.0 || tilt_deg(T) <= options.max_tilt_deg) kept.push_back(T);
  }
  return kept;
}

}  // namespace eadreg
