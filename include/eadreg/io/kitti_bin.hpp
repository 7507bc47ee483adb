#pragma once
// KITTI Velodyne scans (.bin): a headerless array of little-endian float32
// records x y z intensity, 16 bytes per point.
#include <cstddef>
#include <string>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/io/parse_util.hpp"
#include "eadreg/io/scan.hpp"

namespace eadreg {
namespace io {

/// Parses a KITTI .bin image held in memory; `name` is used in error messages.
/// format_error when the size is not a positive multiple of 16 bytes or a value
/// is NaN/Inf (unless `policy` is NonFinite::drop).
inline Scan parse_kitti_bin(const char* data, std::size_t size, const std::string& name,
                            NonFinite policy = NonFinite::reject) {
  constexpr std::size_t kRecord = 16;
  if (size == 0) throw format_error(name + ": empty file, expected float32 x y z intensity records");
  if (size % kRecord != 0) {
    throw format_error(name + ": size " + std::to_string(size) +
                       " bytes is not a multiple of 16 (float32 x y z intensity per point)");
  }
  const std::size_t n = size / kRecord;
  if (n > detail::kMaxPoints) throw format_error(name + ": too many points (" + std::to_string(n) + ")");
  detail::ScanBuilder builder(name, n, true, policy);
  const unsigned char* bytes = reinterpret_cast<const unsigned char*>(data);
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned char* p = bytes + i * kRecord;
    builder.add(i, detail::load_le<float>(p), detail::load_le<float>(p + 4), detail::load_le<float>(p + 8),
                detail::load_le<float>(p + 12));
  }
  return builder.finish();
}

/// Reads a KITTI .bin file. io_error when it cannot be read, format_error as
/// parse_kitti_bin.
inline Scan read_kitti_bin(const std::string& path, NonFinite policy = NonFinite::reject) {
  const std::string bytes = detail::read_file_bytes(path);
  return parse_kitti_bin(bytes.data(), bytes.size(), path, policy);
}

/// Encodes a cloud as a KITTI .bin image; intensity is 0 when not given.
inline std::string encode_kitti_bin(const Points3f& xyz, const Eigen::VectorXf* intensity = nullptr,
                                    const std::string& name = "kitti bin") {
  detail::check_writable(name, xyz, intensity);
  std::string out;
  out.reserve(static_cast<std::size_t>(xyz.cols()) * 16);
  for (Eigen::Index i = 0; i < xyz.cols(); ++i) {
    detail::store_le<float>(out, xyz(0, i));
    detail::store_le<float>(out, xyz(1, i));
    detail::store_le<float>(out, xyz(2, i));
    detail::store_le<float>(out, intensity != nullptr ? (*intensity)(i) : 0.0f);
  }
  return out;
}

/// Writes a KITTI .bin file. invalid_argument for an empty or non-finite cloud
/// or a mismatched intensity size; io_error when the file cannot be written.
inline void write_kitti_bin(const std::string& path, const Points3f& xyz,
                            const Eigen::VectorXf* intensity = nullptr) {
  detail::write_file_bytes(path, encode_kitti_bin(xyz, intensity, path));
}

}  // namespace io
}  // namespace eadreg
