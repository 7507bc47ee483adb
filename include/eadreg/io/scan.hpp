#pragma once
// The point cloud every reader returns (eadreg::io::Scan) and the internal
// builder that applies the non-finite policy while a reader fills it.
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/io/parse_util.hpp"

namespace eadreg {
namespace io {

/// A scan read from a file, in the sensor frame of that file.
struct Scan {
  /// 3xN coordinates, one point per column; always finite.
  Points3f xyz;
  /// N intensities when the file has an intensity field, else size 0.
  Eigen::VectorXf intensity;
  /// Points removed because of NaN/Inf values (NonFinite::drop, or
  /// drop_where_allowed in a format that allows them).
  std::size_t dropped_non_finite = 0;
};

namespace detail {

/// Collects points with a capacity proven by the reader against the bytes
/// actually present, so a lying header can never trigger a huge allocation.
class ScanBuilder {
 public:
  ScanBuilder(const std::string& name, std::size_t capacity, bool has_intensity, NonFinite policy)
      : name_(name), has_intensity_(has_intensity), policy_(policy) {
    scan_.xyz.resize(3, static_cast<Eigen::Index>(capacity));
    if (has_intensity_) scan_.intensity.resize(static_cast<Eigen::Index>(capacity));
  }

  /// Adds point `index` (its position in the file) unless the policy drops it.
  /// The reader resolves drop_where_allowed first; here it rejects.
  void add(std::size_t index, double x, double y, double z, double intensity = 0.0) {
    const double values[4] = {x, y, z, intensity};
    const char* names[4] = {"x", "y", "z", "intensity"};
    for (int k = 0; k < (has_intensity_ ? 4 : 3); ++k) {
      // Values beyond float range would become Inf once stored (and the
      // narrowing itself is undefined), so they count as non-finite.
      if (!(std::fabs(values[k]) <= static_cast<double>(std::numeric_limits<float>::max()))) {
        if (policy_ == NonFinite::drop) {
          ++scan_.dropped_non_finite;
          return;
        }
        throw format_error(name_ + ": point " + std::to_string(index) + ", field '" + names[k] +
                           "': expected a finite value (NaN/Inf points are rejected), found " +
                           (std::isnan(values[k]) ? std::string("NaN")
                                                  : std::string("a value outside float range")));
      }
    }
    const Eigen::Index c = static_cast<Eigen::Index>(count_++);
    scan_.xyz(0, c) = static_cast<float>(x);
    scan_.xyz(1, c) = static_cast<float>(y);
    scan_.xyz(2, c) = static_cast<float>(z);
    if (has_intensity_) scan_.intensity(c) = static_cast<float>(intensity);
  }

  /// Returns the scan; format_error when no point is left.
  Scan finish() {
    if (count_ == 0) {
      if (scan_.dropped_non_finite > 0) {
        throw format_error(name_ + ": all " + std::to_string(scan_.dropped_non_finite) +
                           " points have NaN/Inf values");
      }
      throw format_error(name_ + ": expected at least one point, found none");
    }
    scan_.xyz.conservativeResize(3, static_cast<Eigen::Index>(count_));
    if (has_intensity_) scan_.intensity.conservativeResize(static_cast<Eigen::Index>(count_));
    return std::move(scan_);
  }

 private:
  std::string name_;
  bool has_intensity_;
  NonFinite policy_;
  Scan scan_;
  std::size_t count_ = 0;
};

/// Checks a cloud before writing it: finite, non-empty, intensity sized to match.
inline void check_writable(const std::string& path, const Points3f& xyz, const Eigen::VectorXf* intensity) {
  if (xyz.cols() == 0) throw invalid_argument(path + ": refusing to write a cloud with no points");
  for (Eigen::Index i = 0; i < xyz.cols(); ++i) {
    if (!xyz.col(i).allFinite()) {
      throw invalid_argument(path + ": point " + std::to_string(i) + " has a NaN or infinite coordinate");
    }
  }
  if (intensity != nullptr) {
    if (intensity->size() != xyz.cols()) {
      throw invalid_argument(path + ": expected " + std::to_string(xyz.cols()) + " intensities, found " +
                             std::to_string(intensity->size()));
    }
    if (!intensity->allFinite()) throw invalid_argument(path + ": intensity has a NaN or infinite value");
  }
}

}  // namespace detail
}  // namespace io
}  // namespace eadreg
