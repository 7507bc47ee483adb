#pragma once
// One entry point for every supported cloud file: dispatches on the file
// extension (.bin = KITTI Velodyne, .ply, .pcd; case-insensitive).
#include <cctype>
#include <filesystem>
#include <system_error>
#include <string>

#include "eadreg/core/error.hpp"
#include "eadreg/io/kitti_bin.hpp"
#include "eadreg/io/pcd.hpp"
#include "eadreg/io/ply.hpp"
#include "eadreg/io/scan.hpp"

namespace eadreg {
namespace io {
namespace detail {

/// Lower-cased extension including the dot ("" when there is none).
inline std::string lower_extension(const std::string& path) {
  const std::size_t slash = path.find_last_of("/\\");
  const std::size_t dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string ext = path.substr(dot);
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

}  // namespace detail

/// Reads a .bin, .ply or .pcd file. io_error for a path that is not a
/// regular file (a directory, say); invalid_argument for any other extension;
/// io_error / format_error as the format's reader.
inline Scan read_point_cloud(const std::string& path, NonFinite policy = NonFinite::reject) {
  std::error_code ec;
  const std::filesystem::file_status status = std::filesystem::status(path, ec);
  if (!ec && std::filesystem::exists(status) && !std::filesystem::is_regular_file(status)) {
    throw io_error(path + ": is " + detail::file_kind(status.type()) +
                   ", expected a point cloud file (.bin, .ply or .pcd)");
  }
  const std::string ext = detail::lower_extension(path);
  if (ext == ".bin") return read_kitti_bin(path, policy);
  if (ext == ".ply") return read_ply(path, policy);
  if (ext == ".pcd") return read_pcd(path, policy);
  throw invalid_argument(path + (ext.empty() ? std::string(": the file name has no extension")
                                             : ": unknown point cloud extension '" + ext + "'") +
                         ", expected .bin (KITTI), .ply or .pcd (the format is chosen by the extension)");
}

/// Writes a .bin, .ply or .pcd file chosen by extension (binary encodings,
/// float32). invalid_argument for any other extension or a bad cloud.
inline void write_point_cloud(const std::string& path, const Points3f& xyz,
                              const Eigen::VectorXf* intensity = nullptr) {
  const std::string ext = detail::lower_extension(path);
  if (ext == ".bin") return write_kitti_bin(path, xyz, intensity);
  if (ext == ".ply") return write_ply(path, xyz, intensity);
  if (ext == ".pcd") return write_pcd(path, xyz, intensity);
  throw invalid_argument(path + ": unknown point cloud extension " + (ext.empty() ? std::string("(none)") : "'" + ext + "'") +
                         ", expected .bin (KITTI), .ply or .pcd");
}

}  // namespace io
}  // namespace eadreg
