#pragma once
// Writes a simulated sequence in the KITTI odometry layout (docs/io.md):
// ROOT/sequences/SS/velodyne/NNNNNN.bin, ROOT/sequences/SS/calib.txt (KITTI
// sequence 00's P0 and Tr), ROOT/poses/SS.txt (camera poses, so that
// T_target_source = Tr⁻¹·P_j⁻¹·P_i·Tr) and ROOT/pairs/SS.txt (HRegNet's pair
// list, exact ground truth). Optionally ROOT/sequences/SS/labels/NNNNNN.label
// (one little-endian uint32 PointLabel per point).
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/io/kitti_bin.hpp"
#include "eadreg/io/kitti_dataset.hpp"
#include "eadreg/sim/simulator.hpp"

namespace eadreg {
namespace sim {

/// What write_sequence writes.
struct SequenceOptions {
  /// Folder name under sequences/, digits only (e.g. "00").
  std::string sequence = "00";
  int frames = 100;
  /// Pair gaps: every (i, i + gap) with both frames written goes to the pair list.
  std::vector<int> gaps = {10};
  bool labels = false;
  /// Called after each frame with (frames done, frames total, points).
  std::function<void(int, int, std::size_t)> progress;
};

namespace detail {
inline std::string row_major_3x4(const Transform& T) {
  std::ostringstream s;
  s.precision(17);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c) s << (r || c ? " " : "") << T(r, c);
  }
  return s.str();
}
inline void write_text_file(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  if (!f || !(f << text) || !f.flush()) throw io_error(path + ": cannot write");
}
}  // namespace detail

/// Simulates `options.frames` frames of `config` and writes them under `root`.
/// Returns the number of pairs written. invalid_argument for bad options,
/// io_error when a file cannot be written.
inline std::size_t write_sequence(const SimConfig& config, const std::string& root, const SequenceOptions& options) {
  validate_config(config);
  if (options.sequence.empty() || options.sequence.find_first_not_of("0123456789") != std::string::npos) {
    throw invalid_argument("sim::write_sequence: sequence must be digits such as 00, found '" + options.sequence + "'");
  }
  if (options.frames < 1 || options.frames > Simulator::kMaxFrames) {
    throw invalid_argument("sim::write_sequence: frames must be in [1, " + std::to_string(Simulator::kMaxFrames) +
                           "], found " + std::to_string(options.frames));
  }
  for (int gap : options.gaps) {
    if (gap < 1) throw invalid_argument("sim::write_sequence: gaps must be positive, found " + std::to_string(gap));
  }
  if (root.empty()) throw invalid_argument("sim::write_sequence: empty output folder");
  namespace fs = std::filesystem;
  const fs::path base(root);
  const fs::path seq_dir = base / "sequences" / options.sequence;
  std::error_code ec;
  for (const fs::path& dir : {seq_dir / "velodyne", base / "poses", base / "pairs"}) {
    fs::create_directories(dir, ec);
    if (ec) throw io_error(dir.string() + ": cannot create folder: " + ec.message());
  }
  if (options.labels) {
    fs::create_directories(seq_dir / "labels", ec);
    if (ec) throw io_error((seq_dir / "labels").string() + ": cannot create folder: " + ec.message());
  }

  const Transform Tr = kitti_velo_to_cam();
  const std::string calib =
      "P0: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 0.000000000000e+00 0.000000000000e+00 "
      "7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 "
      "1.000000000000e+00 0.000000000000e+00\nTr: " +
      detail::row_major_3x4(Tr) + "\n";
  detail::write_text_file((seq_dir / "calib.txt").string(), calib);

  Simulator sim(config);
  std::string poses;
  Transform T_world_first = Transform::Identity();
  for (int k = 0; k < options.frames; ++k) {
    const SimulatedScan scan = sim.scan(k);
    char name[32];
    std::snprintf(name, sizeof name, "%06d", k);
    io::write_kitti_bin((seq_dir / "velodyne" / (std::string(name) + ".bin")).string(), scan.xyz, &scan.intensity);
    if (options.labels) {
      std::string bytes(scan.label.size() * 4, '\0');
      for (std::size_t i = 0; i < scan.label.size(); ++i) bytes[4 * i] = static_cast<char>(scan.label[i]);
      detail::write_text_file((seq_dir / "labels" / (std::string(name) + ".label")).string(), bytes);
    }
    if (k == 0) T_world_first = scan.T_world_sensor;
    poses += detail::row_major_3x4(kitti_camera_pose(T_world_first, scan.T_world_sensor, Tr)) + "\n";
    if (options.progress) options.progress(k + 1, options.frames, scan.size());
  }
  detail::write_text_file((base / "poses" / (options.sequence + ".txt")).string(), poses);

  std::vector<io::FramePair> pairs;
  for (int gap : options.gaps) {
    for (long i = 0; i + gap < options.frames; ++i) {
      io::FramePair p;
      p.source = static_cast<std::size_t>(i);
      p.target = static_cast<std::size_t>(i + gap);
      p.T_target_source = sim.T_target_source(static_cast<int>(i), static_cast<int>(i + gap));
      pairs.push_back(p);
    }
  }
  if (!pairs.empty()) io::write_pair_list((base / "pairs" / (options.sequence + ".txt")).string(), pairs);
  return pairs.size();
}

}  // namespace sim
}  // namespace eadreg
