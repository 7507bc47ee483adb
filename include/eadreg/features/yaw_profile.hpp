#pragma once
// A heading profile of one scan, and the relative headings two profiles
// suggest. Not part of the paper: the learned backbone is not invariant to
// a turn about the vertical (it was trained on sources turned by up to
// +-30 degrees), so a source seen from the other direction is turned
// towards the target first (pipeline/heading_search.hpp).
//
// The profile is a polar grid about the sensor (rings by horizontal range,
// sectors by bearing), each cell the height of its highest point above the
// scan's ground level (a low quantile of the heights), as place-recognition
// descriptors of the scan-context family use. Turning the scan about its
// vertical shifts the sectors; the shift whose columns agree best (mean
// cosine of the matched columns' ring profiles) is the relative heading.
#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "eadreg/core/error.hpp"
#include "eadreg/core/transform.hpp"
#include "eadreg/core/types.hpp"

namespace eadreg {

struct YawProfileOptions {
  int rings = 20;
  int sectors = 60;           ///< 6 degrees each
  double max_range_m = 60.0;  ///< cloud units; farther points are left out
  double ground_quantile = 0.1;  ///< the heights' quantile taken as the ground level

  void validate() const {
    if (rings < 1 || sectors < 4) throw invalid_argument("YawProfileOptions: need rings >= 1 and sectors >= 4");
    if (!(max_range_m > 0.0 && std::isfinite(max_range_m))) {
      throw invalid_argument("YawProfileOptions: max_range_m must be finite and > 0");
    }
    if (!(ground_quantile >= 0.0 && ground_quantile <= 1.0)) {
      throw invalid_argument("YawProfileOptions: ground_quantile must be in [0, 1]");
    }
  }
};

/// rings x sectors heights above the ground level (0: no point in the cell).
using YawProfile = Eigen::MatrixXf;

inline YawProfile yaw_profile(const Points3f& cloud, const YawProfileOptions& o) {
  o.validate();
  YawProfile profile = YawProfile::Zero(o.rings, o.sectors);
  if (cloud.cols() == 0) return profile;
  std::vector<float> heights(cloud.row(2).data(), cloud.row(2).data() + cloud.cols());
  const auto quantile = heights.begin() + static_cast<std::ptrdiff_t>(o.ground_quantile * static_cast<double>(heights.size() - 1));
  std::nth_element(heights.begin(), quantile, heights.end());
  const float ground = *quantile;
  constexpr double two_pi = 2.0 * detail::kPi;
  for (Eigen::Index i = 0; i < cloud.cols(); ++i) {
    const double range = std::hypot(cloud(0, i), cloud(1, i));
    if (range >= o.max_range_m) continue;
    const double bearing = std::atan2(cloud(1, i), cloud(0, i)) + 0.5 * two_pi;  // [0, 2 pi]
    const auto ring = static_cast<Eigen::Index>(range / o.max_range_m * o.rings);
    const auto sector = std::min<Eigen::Index>(o.sectors - 1, static_cast<Eigen::Index>(bearing / two_pi * o.sectors));
    profile(ring, sector) = std::max(profile(ring, sector), cloud(2, i) - ground);
  }
  return profile;
}

/// For each sector shift k, how well the source turned by k sectors
/// (counter-clockwise, k * 360 / sectors degrees) agrees with the target:
/// the mean cosine of the ring profiles of the columns both have.
inline std::vector<double> yaw_agreement(const YawProfile& source, const YawProfile& target) {
  if (source.rows() != target.rows() || source.cols() != target.cols()) {
    throw invalid_argument("yaw_agreement: the profiles differ in size");
  }
  const Eigen::Index sectors = source.cols();
  const Eigen::RowVectorXf source_norms = source.colwise().norm(), target_norms = target.colwise().norm();
  std::vector<double> agreement(static_cast<std::size_t>(sectors), 0.0);
  for (Eigen::Index k = 0; k < sectors; ++k) {
    double sum = 0.0;
    int matched = 0;
    for (Eigen::Index j = 0; j < sectors; ++j) {
      const Eigen::Index t = (j + k) % sectors;
      if (source_norms(j) <= 0.0f || target_norms(t) <= 0.0f) continue;
      sum += source.col(j).dot(target.col(t)) / (source_norms(j) * target_norms(t));
      ++matched;
    }
    agreement[static_cast<std::size_t>(k)] = matched > 0 ? sum / matched : 0.0;
  }
  return agreement;
}

}  // namespace eadreg
