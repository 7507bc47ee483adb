#pragma once
// eadreg odometry: frame-to-frame registration over a sequence (docs/odometry.md).
// Poses go out in the KITTI format, one line per frame first..last; a frame
// without a pose (skipped, missing or unreadable, or not registered) is a
// line of 12 "nan".
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <time.h>

#include <eadreg/eadreg.hpp>
#include <eadreg/io/kitti_dataset.hpp>
#include <eadreg/io/point_cloud_file.hpp>
#include <eadreg/odometry/odometry.hpp>
#include <eadreg/odometry/trajectory_metrics.hpp>

#include "args.hpp"
#include "common.hpp"
#include "json.hpp"
#include "output_file.hpp"
#include "progress.hpp"

namespace eadreg::cli {

namespace odometry_detail {

inline double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

/// "I:J" -> (I, J): scan J is read in place of frame I.
inline std::pair<std::size_t, std::size_t> parse_replace(const std::string& text) {
  const auto colon = text.find(':');
  std::size_t a = 0, b = 0, used_a = 0, used_b = 0;
  try {
    if (colon != std::string::npos) {
      a = std::stoul(text.substr(0, colon), &used_a);
      b = std::stoul(text.substr(colon + 1), &used_b);
    }
  } catch (const std::exception&) {
    used_a = 0;
  }
  if (colon == std::string::npos || used_a != colon || used_b != text.size() - colon - 1 || used_a == 0 || used_b == 0) {
    throw usage_error("--replace: expected FRAME:SCAN (frame indices), found '" + text + "'");
  }
  return {a, b};
}

/// CPU time of this thread (ms): with one thread, the work itself, whatever
/// else the machine runs.
inline double thread_cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

/// The largest frame number of a scan file NNNNNN.ext in `dir` (ext one of
/// `extensions`) at or after `first`: the end of the range without --last.
/// Frames missing before it are gaps, not the end.
inline std::optional<std::size_t> last_scan_frame(const std::string& dir, const std::set<std::string>& extensions,
                                                  std::size_t first) {
  std::error_code ec;
  std::filesystem::directory_iterator it(dir, ec);
  if (ec) throw io_error(dir + ": cannot list the scans: " + ec.message());
  std::optional<std::size_t> last;
  for (const auto& entry : it) {
    const std::string stem = entry.path().stem().string();
    const bool digits = stem.size() >= 6 && stem.size() <= 9 && stem.find_first_not_of("0123456789") == std::string::npos;
    if (!digits || (stem.size() > 6 && stem[0] == '0') || !extensions.count(entry.path().extension().string())) continue;
    const auto frame = static_cast<std::size_t>(std::stoul(stem));
    if (frame >= first && (!last || frame > *last)) last = frame;
  }
  return last;
}

struct FrameRecord {
  std::size_t id = 0, scan = 0;
  bool skipped = false;
  std::string missing;  ///< non-empty: the scan could not be read (why); a gap
  double cpu_ms = 0.0;
  double step_rte_m = -1.0, step_rre_deg = -1.0;  ///< of the registration against the ground truth; -1: none
  OdometryStep step;
};

/// One frame's entry of --json's "frames" (docs/odometry.md).
inline void write_frame_json(JsonWriter& j, const FrameRecord& rec) {
  j.begin_object().field("frame", rec.id).field("scan", rec.scan);
  if (rec.skipped) {
    j.field("status", "skipped").end_object();
    return;
  }
  if (!rec.missing.empty()) {
    j.field("status", "missing").field("has_pose", false).field("error", rec.missing).end_object();
    return;
  }
  const OdometryStep& s = rec.step;
  j.field("has_pose", s.has_pose).field("segment", s.segment).field("segment_start", s.segment_start);
  j.field("ms", s.ms).field("cpu_ms", rec.cpu_ms);
  if (rec.step_rte_m >= 0) j.field("step_rte_m", rec.step_rte_m).field("step_rre_deg", rec.step_rre_deg);
  if (s.registered) {
    j.field("reference", s.reference).field("status", to_string(s.result.status)).field("message", s.result.message);
    j.field("path", to_string(s.result.path)).field("guessed", s.guessed).field("deskewed", s.deskewed).field("prior_message", s.result.prior_message);
    j.field("structure_ratio", s.result.structure_ratio).field("inlier_ratio", s.result.inlier_ratio);
    // Predicted standard deviation of the translation from the information matrix.
    const Information6d& info = s.result.information;
    if (info.allFinite() && info.ldlt().isPositive() && info.determinant() > 0) {
      j.field("predicted_translation_std_m", std::sqrt(info.inverse().bottomRightCorner<3, 3>().trace()));
    }
    j.key("stage_ms").begin_object();
    for (const auto& st : s.result.stage_times) j.field(st.stage, st.ms);
    j.end_object();
  } else {
    j.field("status", "first");
  }
  j.end_object();
}

/// The KITTI pose file: one line per frame, 12 "nan" where it has no pose.
template <class CameraPose>
std::string kitti_pose_lines(const std::vector<FrameRecord>& records, const CameraPose& camera_pose) {
  std::string text;
  char buf[64];
  for (const FrameRecord& rec : records) {
    const bool has = !rec.skipped && rec.step.has_pose;
    const Transform P = has ? camera_pose(rec.step.T_world_sensor) : Transform::Identity();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) {
        if (has) {
          std::snprintf(buf, sizeof buf, "%.9e", P(r, c));
          text += buf;
        } else {
          text += "nan";
        }
        text += (r == 2 && c == 3) ? '\n' : ' ';
      }
    }
  }
  return text;
}

}  // namespace odometry_detail

inline int cmd_odometry(const std::vector<std::string>& argv) {
  using namespace odometry_detail;
  const std::set<std::string> own{"kitti", "seq", "scans", "prior", "first", "last", "skip", "replace", "max-gap", "out", "json"};
  std::set<std::string> valued = pipeline_valued_options();
  valued.insert(own.begin(), own.end());
  std::set<std::string> flags = pipeline_flags();
  flags.insert("deskew");
  const Args args(argv, valued, flags);
  if (!args.positional().empty()) throw usage_error("odometry takes no positional argument, found '" + args.positional()[0] + "'");
  const std::string out_path = args.require("out");
  // Outputs are opened before the work, so that a bad path fails at once.
  OutputFile poses_out(out_path);
  std::unique_ptr<OutputFile> json_out;
  if (args.has("json")) json_out = std::make_unique<OutputFile>(args.get("json", ""));
  const bool kitti = args.has("kitti");
  if (kitti == args.has("scans")) throw usage_error("odometry: give the scans with --kitti ROOT --seq SS or --scans DIR");
  std::optional<io::KittiSequence> seq;
  if (kitti) seq.emplace(args.get("kitti", ""), args.get("seq", "00"));
  const std::string scan_dir = kitti ? "" : args.get("scans", "");
  const auto scan_path = [&](std::size_t frame) { return kitti ? seq->scan_path(frame) : find_scan(scan_dir, frame); };
  const auto first = static_cast<std::size_t>(args.integer("first", 0, 0, 1 << 30));
  std::size_t last = 0;
  if (args.has("last")) {
    last = static_cast<std::size_t>(args.integer("last", 0, 0, 1 << 30));
  } else {
    const std::string dir = kitti ? seq->sequence_dir() + "/velodyne" : scan_dir;
    const auto found = last_scan_frame(dir, kitti ? std::set<std::string>{".bin"} : std::set<std::string>{".bin", ".ply", ".pcd"}, first);
    if (!found) throw io_error(dir + ": no scan at or after frame " + std::to_string(first));
    last = *found;
  }
  if (last <= first) throw usage_error("odometry: --last must be after --first");
  const auto skip = static_cast<std::size_t>(args.integer("skip", 0, 0, 1 << 30));
  if (skip == 1) throw usage_error("--skip 1 would skip every frame; use 0 (none) or >= 2");
  std::map<std::size_t, std::size_t> replace;
  if (args.has("replace")) replace.insert(parse_replace(args.get("replace", "")));
  OdometryOptions odometry_options;
  odometry_options.prior = motion_prior_from_string(args.get("prior", "constant-velocity"));
  odometry_options.max_gap = static_cast<int>(args.integer("max-gap", 5, 0, 1 << 20));
  odometry_options.deskew.enabled = args.flag("deskew");

  const ModelPipeline pipeline(load_model(resolve_model_path(args)), pipeline_options(args, "odometry"));
  check_pipeline_options(pipeline);
  Odometry<ModelPipeline> odometry(pipeline, odometry_options);

  std::vector<FrameRecord> records;
  std::map<std::size_t, std::size_t> scan_of;  // frame id -> the scan read for it
  Progress progress(last - first + 1);
  for (std::size_t id = first; id <= last; ++id) {
    FrameRecord rec;
    rec.id = id;
    const auto swapped = replace.find(id);
    rec.scan = swapped == replace.end() ? id : swapped->second;
    rec.skipped = skip > 0 && id != first && (id - first) % skip == 0;
    scan_of[id] = rec.scan;
    std::optional<io::Scan> scan;
    if (!rec.skipped) {
      try {
        scan = read_scan(scan_path(rec.scan), args, io::NonFinite::reject);
      } catch (const error& e) {
        rec.missing = e.what();
        std::fprintf(stderr, "eadreg: frame %zu: %s; a gap ('nan' line), the next frame is registered without a prior\n",
                     id, e.what());
        rec.step = odometry.add_missing(id);
      }
    }
    if (scan) {
      const double cpu0 = thread_cpu_ms();
      rec.step = odometry.add(id, scan->xyz);
      rec.cpu_ms = thread_cpu_ms() - cpu0;
      if (rec.step.registered && kitti && seq->has_poses() && std::max(rec.scan, scan_of[rec.step.reference]) < seq->num_poses()) {
        const PairMetrics m = evaluate_pair(rec.step.result.T_target_source,
                                            seq->T_target_source(rec.scan, scan_of[rec.step.reference]));
        rec.step_rte_m = m.rte_m;
        rec.step_rre_deg = m.rre_deg;
      }
    }
    records.push_back(std::move(rec));
    progress.advance();
  }
  progress.finish();
  const auto read = [](const FrameRecord& rec) { return !rec.skipped && rec.missing.empty(); };
  if (std::none_of(records.begin(), records.end(), read)) {
    throw io_error("odometry: no scan of frames " + std::to_string(first) + ".." + std::to_string(last) + " could be read");
  }

  // Poses: sensor frame, or KITTI's camera frame when there is a calib.txt.
  const Transform Tr = kitti ? seq->T_camera_velodyne() : Transform::Identity();
  const auto camera_pose = [&Tr](const Transform& T_world_sensor) { return Transform(Tr * T_world_sensor * Tr.inverse()); };
  poses_out.write_and_close(kitti_pose_lines(records, camera_pose));

  // Summary.
  std::vector<double> ms, cpu_ms;
  std::vector<std::size_t> global_frames, failed_frames, missing_frames, segment_starts;
  std::size_t processed = 0, prior_frames = 0;
  for (const FrameRecord& rec : records) {
    if (!rec.missing.empty()) missing_frames.push_back(rec.id);
    if (!read(rec)) continue;
    ++processed;
    ms.push_back(rec.step.ms);
    cpu_ms.push_back(rec.cpu_ms);
    if (rec.step.segment_start && rec.id != first) segment_starts.push_back(rec.id);
    if (!rec.step.registered) continue;
    if (!rec.step.result.ok()) failed_frames.push_back(rec.id);
    if (rec.step.result.path == RegistrationPath::global) {
      global_frames.push_back(rec.id);
    } else {
      ++prior_frames;
    }
  }
  const auto list = [](const std::vector<std::size_t>& v) {
    std::string s;
    for (std::size_t i = 0; i < v.size(); ++i) s += (i ? " " : "") + std::to_string(v[i]);
    return s.empty() ? std::string("-") : s;
  };
  std::printf("frames %zu..%zu: %zu registered scans (prior %s%s), %zu failed, %zu missing, %zu took the global path\n",
              first, last, processed, to_string(odometry_options.prior), odometry_options.deskew.enabled ? ", deskewed" : "",
              failed_frames.size(), missing_frames.size(), global_frames.size());
  std::printf("time per frame (describe + register, ms): median %.1f, p95 %.1f, max %.1f\n", percentile(ms, 0.5),
              percentile(ms, 0.95), ms.empty() ? 0.0 : *std::max_element(ms.begin(), ms.end()));
  std::printf("CPU time per frame (this thread, ms): median %.1f, p95 %.1f\n", percentile(cpu_ms, 0.5),
              percentile(cpu_ms, 0.95));
  std::printf("global path: %s\n", list(global_frames).c_str());
  std::printf("not registered (no pose, 'nan' in %s): %s\n", out_path.c_str(), list(failed_frames).c_str());
  for (const FrameRecord& rec : records) {
    if (!rec.skipped && rec.step.registered && !rec.step.result.ok()) {
      std::printf("  frame %zu -> %zu: %s: %s\n", rec.id, rec.step.reference, to_string(rec.step.result.status),
                  rec.step.result.message.c_str());
    }
  }
  std::printf("missing or unreadable scans (no pose, 'nan' in %s): %s\n", out_path.c_str(), list(missing_frames).c_str());
  for (const FrameRecord& rec : records) {
    if (!rec.missing.empty()) std::printf("  frame %zu: %s\n", rec.id, rec.missing.c_str());
  }
  if (!segment_starts.empty()) std::printf("new segments (chain broken) at: %s\n", list(segment_starts).c_str());

  std::optional<TrajectoryErrors> errors;
  if (kitti && seq->has_poses() && last < seq->num_poses()) {
    std::vector<TrajectoryPose> poses(records.size());
    for (std::size_t k = 0; k < records.size(); ++k) {
      const FrameRecord& rec = records[k];
      // A replaced frame's scan is not the frame's: no ground truth for it.
      poses[k].valid = !rec.skipped && rec.step.has_pose && rec.scan == rec.id;
      poses[k].segment = rec.step.segment;
      poses[k].estimate = camera_pose(rec.step.T_world_sensor);
      poses[k].ground_truth = seq->poses()[rec.id];
    }
    errors = trajectory_errors(poses, 10);
    const TrajectoryErrors& e = *errors;
    std::printf("ground truth: path %.1f m; end-point drift %.3f m = %.2f%% of the path, %.3f deg\n", e.path_length_m,
                e.end_point_drift_m, e.end_point_drift_pct, e.end_point_rotation_deg);
    if (e.segments.empty()) {
      std::printf("KITTI segment errors: none (the path is shorter than 100 m)\n");
    } else {
      std::printf("KITTI segment errors: %.2f%% translation, %.3f deg/100 m rotation (", e.translation_pct,
                  e.rotation_deg_per_100m);
      for (std::size_t s = 0; s < e.segments.size(); ++s) {
        std::printf("%s%.0f m: %.2f%% %.3f", s ? "; " : "", e.segments[s].length_m, e.segments[s].translation_pct,
                    e.segments[s].rotation_deg_per_100m);
      }
      std::printf(")\n");
    }
    std::printf("pairs (i, i+10) from the chained poses: %zu, RTE mean %.3f median %.3f max %.3f m, RRE mean %.3f median %.3f max %.3f deg\n",
                e.pairs, e.pair_rte_mean_m, e.pair_rte_median_m, e.pair_rte_max_m, e.pair_rre_mean_deg,
                e.pair_rre_median_deg, e.pair_rre_max_deg);
  }

  if (json_out) {
    JsonWriter j;
    j.begin_object();
    j.field("first", first).field("last", last).field("prior", to_string(odometry_options.prior))
        .field("deskew", odometry_options.deskew.enabled);
    j.field("skip", skip).field("processed", processed).field("failed", failed_frames.size());
    j.field("missing", missing_frames.size()).key("missing_frames").begin_array();
    for (const std::size_t id : missing_frames) j.value(id);
    j.end_array();
    j.field("global_path", global_frames.size()).field("prior_path", prior_frames).field("segments", odometry.segments());
    j.field("time_median_ms", percentile(ms, 0.5)).field("time_p95_ms", percentile(ms, 0.95));
    j.field("cpu_median_ms", percentile(cpu_ms, 0.5)).field("cpu_p95_ms", percentile(cpu_ms, 0.95));
    if (errors) {
      j.key("errors").begin_object();
      j.field("path_length_m", errors->path_length_m).field("end_point_drift_m", errors->end_point_drift_m);
      j.field("end_point_drift_pct", errors->end_point_drift_pct).field("end_point_rotation_deg", errors->end_point_rotation_deg);
      j.field("segment_translation_pct", errors->translation_pct).field("segment_rotation_deg_per_100m", errors->rotation_deg_per_100m);
      j.field("pairs", errors->pairs).field("pair_rte_mean_m", errors->pair_rte_mean_m).field("pair_rte_median_m", errors->pair_rte_median_m);
      j.field("pair_rre_mean_deg", errors->pair_rre_mean_deg).field("pair_rre_median_deg", errors->pair_rre_median_deg);
      j.end_object();
    }
    j.key("frames").begin_array();
    for (const FrameRecord& rec : records) write_frame_json(j, rec);
    j.end_array().end_object();
    json_out->write_and_close(j.str() + "\n");
  }
  finish_stdout();
  return 0;  // failed and missing frames are results, reported above
}

}  // namespace eadreg::cli
