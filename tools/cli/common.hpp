#pragma once
// Shared by the eadreg subcommands: model lookup, presets and ablation
// options, and the list of pairs to evaluate or dump.
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <set>
#include <fstream>
#include <string>
#include <vector>

#include <eadreg/io/kitti_correction.hpp>
#include <eadreg/io/kitti_dataset.hpp>
#include <eadreg/io/point_cloud_file.hpp>
#include <eadreg/nn/weights_file.hpp>
#include <eadreg/pipeline/model.hpp>
#include <eadreg/pipeline/presets.hpp>

#include "args.hpp"
#include "pipeline_flags.hpp"

namespace eadreg::cli {

/// How every subcommand reads scans: NaN points are dropped (and counted)
/// where the format allows them (PCD), an error elsewhere.
constexpr io::NonFinite kScanPolicy = io::NonFinite::drop_where_allowed;

/// Options every registering subcommand accepts: the option table's
/// (pipeline_flags.hpp), the model, the preset and the scans' correction.
inline const std::set<std::string>& pipeline_valued_options() {
  static const std::set<std::string> o = [] {
    std::set<std::string> valued = option_flags(true);
    valued.insert({"weights", "preset", "vertical-angle-correction"});
    return valued;
  }();
  return o;
}
inline const std::set<std::string>& pipeline_flags() {
  static const std::set<std::string> f = option_flags(false);
  return f;
}

/// Reads a scan as every registering subcommand does; with
/// --vertical-angle-correction DEG (KITTI's recorded HDL-64E scans only,
/// io/kitti_correction.hpp) every point is raised by DEG degrees.
inline io::Scan read_scan(const std::string& path, const Args& args, io::NonFinite policy = kScanPolicy) {
  io::Scan scan = io::read_point_cloud(path, policy);
  if (args.has("vertical-angle-correction")) {
    io::correct_vertical_angle(scan.xyz, args.real("vertical-angle-correction", 0.0, -10.0, 10.0));
  }
  return scan;
}

/// --weights, else $EADREG_MODEL, else the model next to the binary's
/// install prefix, else the source tree's models/ (for a build tree).
inline std::string resolve_model_path(const Args& args) {
  if (args.has("weights")) {
    const std::string path = args.get("weights", "");
    if (path.empty()) throw usage_error("--weights: expected a weights file (.eadw), found an empty name");
    return path;
  }
  if (const char* env = std::getenv("EADREG_MODEL")) {
    if (*env == '\0') throw usage_error("EADREG_MODEL is set but empty: set it to a weights file (.eadw) or unset it");
    return env;
  }
  for (const std::string& candidate : {std::string(EADREG_INSTALLED_MODEL), std::string(EADREG_SOURCE_MODEL)}) {
    if (std::ifstream(candidate).good()) return candidate;
  }
  throw usage_error("no model found: pass --weights FILE or set EADREG_MODEL (looked in " +
                    std::string(EADREG_INSTALLED_MODEL) + " and " + std::string(EADREG_SOURCE_MODEL) + ")");
}

/// Loads a weights file; every failure is an eadreg::error naming the path
/// (only regular files are read: a directory or /dev/zero is refused).
inline std::shared_ptr<const Model> load_model(const std::string& path) {
  const std::string bytes = io::read_regular_file(path);
  return Model::from_weights(WeightsFile::parse(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size(), path));
}

/// The options' own checks (Pipeline::check_options), which need the model,
/// as command-line errors; called before any scan is read.
template <class P>
void check_pipeline_options(const P& pipeline) {
  try {
    pipeline.check_options();
  } catch (const invalid_argument& e) {
    std::string what = e.what();
    if (what.rfind("Pipeline: ", 0) == 0) what = what.substr(10);
    throw usage_error(what);
  }
}

/// --detector-sigma-power: p of the learned detector's w = 1/(σ^p + 1e-5).
inline float detector_sigma_power_option(const Args& args) {
  return static_cast<float>(args.real("detector-sigma-power", 1.0, 0.01, 16.0));
}

/// FPFH radii beyond this (m) take seconds to minutes per scan; a warning says so.
constexpr double kSlowRadiusM = 5.0;

/// Warns when an FPFH radius (m) makes FPFH slow.
inline void warn_if_slow_radius(double radius) {
  if (radius > kSlowRadiusM) {
    std::fprintf(stderr,
                 "eadreg: warning: --radius %g m: FPFH gathers every point within the radius, which takes seconds "
                 "to minutes per scan beyond %g m (the default preset uses 2 m)\n",
                 radius, kSlowRadiusM);
  }
}

/// --radius R (FPFH, m), with a warning when R makes FPFH slow.
inline float radius_option(const Args& args) {
  const double radius = args.real("radius", 2.0, 0.05, 100.0);
  warn_if_slow_radius(radius);
  return static_cast<float>(radius);
}

/// "256,512,1024" -> {256, 512, 1024}: superpoints per level, coarse first.
inline std::vector<std::size_t> parse_levels(const std::string& text) {
  std::vector<std::size_t> levels;
  for (const std::string& item : split_commas(text)) {
    std::size_t used = 0;
    long long v = 0;
    try {
      v = std::stoll(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (item.empty() || used != item.size() || v < 1 || v > 1000000) {
      throw usage_error("--levels: expected counts like 256,512,1024, found '" + text + "'" +
                        (item.empty() ? " (an empty item)" : ""));
    }
    levels.push_back(static_cast<std::size_t>(v));
  }
  if (levels.size() < 2) throw usage_error("--levels: need a coarse and at least one fine level");
  return levels;
}

/// The preset (--preset) with the options given on the command line.
inline PipelineOptions pipeline_options(const Args& args, const std::string& default_preset = "kitti") {
  const std::string preset = args.get("preset", default_preset);
  PipelineOptions o;
  if (preset == "kitti" || preset == "default") {
    o = presets::kitti();
  } else if (preset == "paper") {
    o = presets::paper();
  } else if (preset == "odometry") {
    o = presets::odometry();
  } else {
    throw usage_error("--preset: expected 'kitti' (default), 'paper' or 'odometry', found '" + preset + "'");
  }
  // Read with each scan (read_scan), checked here before any scan is read.
  if (args.has("vertical-angle-correction")) args.real("vertical-angle-correction", 0.0, -10.0, 10.0);
  apply_option_flags(args, o);
  if (args.has("radius") || args.has("descriptor_radii")) {
    for (float radius : o.descriptor_radii) warn_if_slow_radius(radius);
  }
  return o;
}

/// A pair to process: scan paths and ground truth.
struct PairJob {
  std::size_t source = 0, target = 0;
  std::string source_path, target_path;
  Transform T_target_source = Transform::Identity();
  std::string error;  ///< non-empty when a scan is missing: eval records it for the pair
};

/// DIR/NNNNNN.bin, .ply or .pcd, whichever exists.
inline std::string find_scan(const std::string& dir, std::size_t frame) {
  char stem[32];
  std::snprintf(stem, sizeof stem, "%06zu", frame);
  for (const char* ext : {".bin", ".ply", ".pcd"}) {
    const std::string path = dir + "/" + stem + ext;
    if (std::ifstream(path).good()) return path;
  }
  throw io_error(dir + "/" + stem + ".{bin,ply,pcd}: no scan for frame " + std::to_string(frame));
}

/// From `--kitti ROOT --seq SS [--interval N]` (pair list under ROOT/pairs
/// overrides poses where present) or `--pairs FILE --scans DIR`.
inline std::vector<PairJob> pair_jobs(const Args& args) {
  std::vector<PairJob> jobs;
  if (args.has("kitti")) {
    if (args.has("pairs") || args.has("scans")) throw usage_error("use either --kitti/--seq or --pairs/--scans, not both");
    const io::KittiSequence seq(args.get("kitti", ""), args.get("seq", "00"));
    const auto interval = static_cast<std::size_t>(args.integer("interval", 10, 1, 100000));
    std::vector<io::FramePair> listed;
    if (std::ifstream(seq.pair_list_path()).good()) listed = io::read_pair_list(seq.pair_list_path());
    for (const io::FramePair& p : seq.pairs(interval, listed)) {
      jobs.push_back({p.source, p.target, seq.scan_path(p.source), seq.scan_path(p.target), p.T_target_source, ""});
    }
  } else if (args.has("pairs")) {
    const std::string dir = args.require("scans");
    for (const io::FramePair& p : io::read_pair_list(args.get("pairs", ""))) {
      PairJob job{p.source, p.target, "", "", p.T_target_source, ""};
      try {
        job.source_path = find_scan(dir, p.source);
        job.target_path = find_scan(dir, p.target);
      } catch (const io_error& e) {
        job.error = e.what();
      }
      jobs.push_back(std::move(job));
    }
  } else {
    throw usage_error("give the pairs with --kitti ROOT --seq SS [--interval N], or --pairs FILE --scans DIR");
  }
  if (jobs.empty()) throw usage_error("no pairs to process");
  return jobs;
}

}  // namespace eadreg::cli
