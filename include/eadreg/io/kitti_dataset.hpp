#pragma once
// The KITTI odometry layout (docs/io.md): ROOT/sequences/SS/velodyne/NNNNNN.bin,
// ROOT/sequences/SS/calib.txt (line "Tr:" = T_camera_velodyne), ROOT/poses/SS.txt
// (one camera pose T_camera0_cameraK per line, 12 numbers = 3x4 row-major), and
// pair lists in HRegNet's format ("src dst" then T_target_source, 3x4 row-major).
// For a pair of frames, T_target_source = Tr^-1 * P_target^-1 * P_source * Tr
// maps source Velodyne points into the target Velodyne frame.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/io/kitti_bin.hpp"
#include "eadreg/io/parse_util.hpp"
#include "eadreg/io/scan.hpp"

namespace eadreg {
namespace io {

/// One registration pair of a sequence: scan `source` registered onto scan `target`.
struct FramePair {
  /// Where the ground truth came from.
  enum class Origin { poses, pair_list };
  std::size_t source = 0;
  std::size_t target = 0;
  /// Maps source Velodyne points into the target Velodyne frame.
  Transform T_target_source = Transform::Identity();
  Origin origin = Origin::pair_list;
};

namespace detail {

/// Largest deviation of a 3x4 block from a rigid transform that a reader
/// accepts: max |RᵀR − I| (text files carry about 6-17 significant digits).
constexpr double kRigidTolerance = 1e-3;

/// Describes why the top 3x4 of T is not rigid, or returns "" when it is.
inline std::string rigid_problem(const Transform& T) {
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  const double orth = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (!(orth <= kRigidTolerance)) {
    return "expected a rotation in the left 3x3 (max |R^T R - I| <= 1e-3), found " + std::to_string(orth);
  }
  if (R.determinant() <= 0) return "expected a rotation with determinant +1, found a reflection";
  return "";
}

/// Parses `count` finite numbers from the tokenizer's current line into `out`
/// (row-major), naming the file, line and field in every error.
inline void parse_numbers_on_line(Tokenizer& tok, std::size_t count, double* out, const std::string& name,
                                  std::size_t line, const std::string& field) {
  for (std::size_t k = 0; k < count; ++k) {
    const Token t = tok.next_on_line();
    if (t.empty()) {
      throw format_error(name + ": line " + std::to_string(line) + ": field '" + field + "': expected " +
                         std::to_string(count) + " numbers, found " + std::to_string(k));
    }
    if (!parse_real(t.data, t.size, out[k]) || !std::isfinite(out[k])) {
      throw format_error(name + ": line " + std::to_string(line) + ": field '" + field + "' value " +
                         std::to_string(k + 1) + " of " + std::to_string(count) + ": expected a finite number, found " +
                         quote(t.data, t.size));
    }
  }
  if (!tok.line_ended()) {
    std::size_t extra = 0;
    while (!tok.next_on_line().empty()) ++extra;
    throw format_error(name + ": line " + std::to_string(line) + ": field '" + field + "': expected " +
                       std::to_string(count) + " numbers, found " + std::to_string(count + extra));
  }
}

/// Builds a 4x4 transform from 12 row-major numbers and checks that it is rigid.
inline Transform transform_from_3x4(const double* v, const std::string& name, std::size_t line,
                                    const std::string& field) {
  Transform T = Transform::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) T(r, c) = v[r * 4 + c];
  const std::string problem = rigid_problem(T);
  if (!problem.empty()) {
    throw format_error(name + ": line " + std::to_string(line) + ": field '" + field + "': " + problem);
  }
  return T;
}

/// Line-by-line driver: calls f(tokenizer, line number) for each non-blank line.
template <typename F>
void for_each_text_line(const char* data, std::size_t size, const std::string& name, F&& f) {
  if (size == 0) throw format_error(name + ": empty file");
  LineReader lines(data, size);
  Line line{};
  while (lines.next(line)) {
    Tokenizer tok(line.data, line.size, line.number);
    if (tok.at_end()) continue;
    f(tok, line.number);
  }
}

inline void append_double(std::string& out, double v) {
  char buf[64];
  // Shortest text that reads back to the same double: full precision, no locale.
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  out.append(buf, r.ptr);
}

}  // namespace detail

/// Parses a KITTI calib.txt held in memory and returns its "Tr:" line as
/// T_camera_velodyne. Every non-blank line must be "KEY: numbers"; Tr must be
/// 12 finite numbers forming a rigid transform. format_error otherwise.
inline Transform parse_calib(const char* data, std::size_t size, const std::string& name) {
  Transform T_camera_velodyne = Transform::Identity();
  std::size_t tr_line = 0;
  detail::for_each_text_line(data, size, name, [&](detail::Tokenizer& tok, std::size_t line) {
    const detail::Token key = tok.next_on_line();
    if (key.size < 2 || key.data[key.size - 1] != ':') {
      throw format_error(name + ": line " + std::to_string(line) + ": expected 'KEY:' followed by numbers, found " +
                         detail::quote(key.data, key.size));
    }
    const std::string field(key.data, key.size - 1);
    if (field == "Tr") {
      if (tr_line != 0) {
        throw format_error(name + ": line " + std::to_string(line) + ": field 'Tr' given twice (first on line " +
                           std::to_string(tr_line) + ")");
      }
      double v[12];
      detail::parse_numbers_on_line(tok, 12, v, name, line, field);
      T_camera_velodyne = detail::transform_from_3x4(v, name, line, field);
      tr_line = line;
      return;
    }
    // Other matrices (P0..P3, Tr_imu_velo, ...) are not used but must be numbers.
    std::size_t k = 0;
    for (detail::Token t = tok.next_on_line(); !t.empty(); t = tok.next_on_line(), ++k) {
      double v = 0.0;
      if (!detail::parse_real(t.data, t.size, v) || !std::isfinite(v)) {
        throw format_error(name + ": line " + std::to_string(line) + ": field '" + field + "' value " +
                           std::to_string(k + 1) + ": expected a finite number, found " + detail::quote(t.data, t.size));
      }
    }
  });
  if (tr_line == 0) throw format_error(name + ": expected a line 'Tr:' with 12 numbers, found none");
  return T_camera_velodyne;
}

/// Reads calib.txt; see parse_calib. io_error when it cannot be read.
inline Transform read_calib(const std::string& path) {
  const std::string bytes = detail::read_file_bytes(path);
  return parse_calib(bytes.data(), bytes.size(), path);
}

/// Parses a KITTI poses file held in memory: line k (from 0) is frame k's
/// camera pose T_camera0_cameraK as 12 numbers (3x4 row-major). A blank line
/// is allowed only at the end (it would shift every later frame index).
inline std::vector<Transform> parse_poses(const char* data, std::size_t size, const std::string& name) {
  std::vector<Transform> poses;
  std::size_t blank_line = 0;
  if (size == 0) throw format_error(name + ": empty file, expected one pose (12 numbers) per line");
  detail::LineReader lines(data, size);
  detail::Line line{};
  while (lines.next(line)) {
    detail::Tokenizer tok(line.data, line.size, line.number);
    if (tok.at_end()) {
      if (blank_line == 0) blank_line = line.number;
      continue;
    }
    if (blank_line != 0) {
      throw format_error(name + ": line " + std::to_string(blank_line) +
                         ": expected a pose (12 numbers), found a blank line before more poses");
    }
    double v[12];
    const std::string field = "pose of frame " + std::to_string(poses.size());
    detail::parse_numbers_on_line(tok, 12, v, name, line.number, field);
    poses.push_back(detail::transform_from_3x4(v, name, line.number, field));
  }
  if (poses.empty()) throw format_error(name + ": expected at least one pose, found only blank lines");
  return poses;
}

/// Reads a poses file; see parse_poses. io_error when it cannot be read.
inline std::vector<Transform> read_poses(const std::string& path) {
  const std::string bytes = detail::read_file_bytes(path);
  return parse_poses(bytes.data(), bytes.size(), path);
}

/// Parses a pair list in HRegNet's format held in memory: each non-blank line
/// is "src dst" (frame indices) then T_target_source as 12 numbers (3x4
/// row-major). format_error for a malformed line, a non-rigid transform or a
/// pair listed twice.
inline std::vector<FramePair> parse_pair_list(const char* data, std::size_t size, const std::string& name) {
  std::vector<FramePair> pairs;
  std::map<std::pair<std::size_t, std::size_t>, std::size_t> first_line;
  detail::for_each_text_line(data, size, name, [&](detail::Tokenizer& tok, std::size_t line) {
    std::uint64_t frames[2] = {0, 0};
    const char* fields[2] = {"src", "dst"};
    for (int k = 0; k < 2; ++k) {
      const detail::Token t = tok.next_on_line();
      if (!detail::parse_uint(t.data, t.size, frames[k]) || frames[k] > detail::kMaxPoints) {
        throw format_error(name + ": line " + std::to_string(line) + ": field '" + fields[k] +
                           "': expected a frame index (non-negative integer), found " +
                           (t.empty() ? std::string("end of line") : detail::quote(t.data, t.size)));
      }
    }
    double v[12];
    detail::parse_numbers_on_line(tok, 12, v, name, line, "T_target_source");
    FramePair pair;
    pair.source = static_cast<std::size_t>(frames[0]);
    pair.target = static_cast<std::size_t>(frames[1]);
    pair.T_target_source = detail::transform_from_3x4(v, name, line, "T_target_source");
    pair.origin = FramePair::Origin::pair_list;
    const auto inserted = first_line.emplace(std::make_pair(pair.source, pair.target), line);
    if (!inserted.second) {
      throw format_error(name + ": line " + std::to_string(line) + ": pair (" + std::to_string(pair.source) + ", " +
                         std::to_string(pair.target) + ") listed twice (first on line " +
                         std::to_string(inserted.first->second) + ")");
    }
    pairs.push_back(pair);
  });
  if (pairs.empty()) throw format_error(name + ": expected at least one pair, found only blank lines");
  return pairs;
}

/// Reads a pair list; see parse_pair_list. io_error when it cannot be read.
inline std::vector<FramePair> read_pair_list(const std::string& path) {
  const std::string bytes = detail::read_file_bytes(path);
  return parse_pair_list(bytes.data(), bytes.size(), path);
}

/// Encodes pairs in HRegNet's format at full double precision (every value
/// reads back bit-identical). invalid_argument for a non-finite or non-rigid
/// transform or a bottom row other than 0 0 0 1.
inline std::string encode_pair_list(const std::vector<FramePair>& pairs) {
  std::string out;
  for (std::size_t p = 0; p < pairs.size(); ++p) {
    const Transform& T = pairs[p].T_target_source;
    const std::string where = "pair " + std::to_string(p) + " (" + std::to_string(pairs[p].source) + ", " +
                              std::to_string(pairs[p].target) + ")";
    if (!T.allFinite()) throw invalid_argument(where + ": T_target_source has a NaN or infinite value");
    if (T(3, 0) != 0 || T(3, 1) != 0 || T(3, 2) != 0 || T(3, 3) != 1) {
      throw invalid_argument(where + ": T_target_source: expected the bottom row 0 0 0 1");
    }
    const std::string problem = detail::rigid_problem(T);
    if (!problem.empty()) throw invalid_argument(where + ": T_target_source: " + problem);
    out += std::to_string(pairs[p].source) + " " + std::to_string(pairs[p].target);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) {
        out += ' ';
        detail::append_double(out, T(r, c));
      }
    }
    out += '\n';
  }
  return out;
}

/// Writes a pair list (see encode_pair_list); io_error when it cannot be written.
inline void write_pair_list(const std::string& path, const std::vector<FramePair>& pairs) {
  detail::write_file_bytes(path, encode_pair_list(pairs));
}

/// T_target_source = Tr^-1 * P_target^-1 * P_source * Tr: source Velodyne ->
/// source camera -> camera 0 -> target camera -> target Velodyne.
inline Transform kitti_T_target_source(const Transform& T_camera_velodyne, const Transform& T_world_camera_source,
                                       const Transform& T_world_camera_target) {
  return T_camera_velodyne.inverse() * T_world_camera_target.inverse() *
         T_world_camera_source * T_camera_velodyne;
}

/// One sequence of a KITTI odometry root. The constructor reads calib.txt
/// (required) and poses/SS.txt (optional: the test sequences have none).
class KittiSequence {
 public:
  /// `sequence` is the folder name, e.g. "00".
  KittiSequence(std::string root, std::string sequence) : root_(std::move(root)), sequence_(std::move(sequence)) {
    if (sequence_.empty()) throw invalid_argument("KittiSequence: empty sequence name");
    T_camera_velodyne_ = read_calib(calib_path());
    std::ifstream probe(poses_path());
    if (probe) poses_ = read_poses(poses_path());
  }
  /// Sequence by number: 0 -> "00".
  KittiSequence(std::string root, int sequence) : KittiSequence(std::move(root), sequence_name(sequence)) {}

  const std::string& root() const { return root_; }
  const std::string& sequence() const { return sequence_; }
  std::string sequence_dir() const { return root_ + "/sequences/" + sequence_; }
  std::string calib_path() const { return sequence_dir() + "/calib.txt"; }
  std::string poses_path() const { return root_ + "/poses/" + sequence_ + ".txt"; }
  /// Where this layout conventionally keeps the sequence's pair list.
  std::string pair_list_path() const { return root_ + "/pairs/" + sequence_ + ".txt"; }
  /// Path of frame's Velodyne scan: ROOT/sequences/SS/velodyne/NNNNNN.bin.
  std::string scan_path(std::size_t frame) const {
    char digits[32];
    std::snprintf(digits, sizeof(digits), "%06zu", frame);
    return sequence_dir() + "/velodyne/" + digits + ".bin";
  }
  /// Reads frame's scan (in its Velodyne frame).
  Scan read_scan(std::size_t frame, NonFinite policy = NonFinite::reject) const {
    return read_kitti_bin(scan_path(frame), policy);
  }

  /// Tr from calib.txt: maps Velodyne points into the camera frame.
  const Transform& T_camera_velodyne() const { return T_camera_velodyne_; }
  bool has_poses() const { return !poses_.empty(); }
  /// Camera poses T_camera0_cameraK, one per frame (empty without a poses file).
  const std::vector<Transform>& poses() const { return poses_; }
  /// Number of frames with a pose.
  std::size_t num_poses() const { return poses_.size(); }

  /// Maps Velodyne points of frame `source` into the Velodyne frame of `target`.
  Transform T_target_source(std::size_t source, std::size_t target) const {
    if (source >= poses_.size() || target >= poses_.size()) {
      throw invalid_argument("KittiSequence " + sequence_ + ": frames (" + std::to_string(source) + ", " +
                             std::to_string(target) + ") need poses, but " + poses_path() + " has " +
                             std::to_string(poses_.size()));
    }
    return kitti_T_target_source(T_camera_velodyne_, poses_[source], poses_[target]);
  }

  /// Pairs (i, i + interval) for every i with both poses, ground truth from
  /// the poses.
  std::vector<FramePair> pairs(std::size_t interval) const { return pairs(interval, {}); }

  /// As above, but a pair in `pair_list` with target = source + interval
  /// replaces the pose-derived ground truth of that pair (or is added when
  /// the poses do not cover it); other listed pairs are ignored. Sorted by source.
  std::vector<FramePair> pairs(std::size_t interval, const std::vector<FramePair>& pair_list) const {
    if (interval == 0) throw invalid_argument("KittiSequence::pairs: interval must be at least 1");
    std::map<std::size_t, FramePair> by_source;
    for (std::size_t i = 0; i + interval < poses_.size(); ++i) {
      FramePair p;
      p.source = i;
      p.target = i + interval;
      p.T_target_source = T_target_source(i, i + interval);
      p.origin = FramePair::Origin::poses;
      by_source[i] = p;
    }
    for (const FramePair& listed : pair_list) {
      if (listed.target < listed.source || listed.target - listed.source != interval) continue;
      FramePair p = listed;
      p.origin = FramePair::Origin::pair_list;
      by_source[p.source] = p;
    }
    std::vector<FramePair> out;
    out.reserve(by_source.size());
    for (const auto& kv : by_source) out.push_back(kv.second);
    return out;
  }

 private:
  static std::string sequence_name(int sequence) {
    if (sequence < 0 || sequence > 99) {
      throw invalid_argument("KittiSequence: sequence number must be 0..99, found " + std::to_string(sequence));
    }
    char digits[8];
    std::snprintf(digits, sizeof(digits), "%02d", sequence);
    return digits;
  }

  std::string root_;
  std::string sequence_;
  Transform T_camera_velodyne_ = Transform::Identity();
  std::vector<Transform> poses_;
};

}  // namespace io
}  // namespace eadreg
