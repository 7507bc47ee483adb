#pragma once
// `eadreg dump`: exports what training needs, per pair, computed by the C++
// library so that training and inference cannot drift (docs/dump-format.md):
// superpoints, descriptors and uncertainties of every level, the BGMM masks
// of the coarse level, and the ground truth.
#include <cmath>
#include <cstdio>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <eadreg/core/transform.hpp>
#include <eadreg/features/learned_backbone.hpp>
#include <eadreg/pipeline/pipeline.hpp>

#include "args.hpp"
#include "common.hpp"
#include "npy.hpp"
#include "output_file.hpp"
#include "progress.hpp"
#include "turn.hpp"

namespace eadreg::cli {

inline void write_level(const std::string& dir, const std::string& side, const std::string& level, const LevelFeatures& f) {
  write_npy_columns(dir + "/" + side + "_" + level + "_xyz.npy", f.points);
  write_npy_columns(dir + "/" + side + "_" + level + "_desc.npy", f.descriptors);
  write_npy(dir + "/" + side + "_" + level + "_unc.npy", "<f4", {static_cast<std::size_t>(f.uncertainties.size())},
            f.uncertainties.data(), sizeof(float) * static_cast<std::size_t>(f.uncertainties.size()));
}

inline void write_mask(const std::string& path, const std::vector<bool>& mask) {
  std::vector<unsigned char> bytes(mask.begin(), mask.end());
  write_npy(path, "|u1", {bytes.size()}, bytes.data(), bytes.size());
}

inline void write_indices(const std::string& path, const NeighbourTable& table) {
  // k x M column-major is M x k row-major: row i = the neighbours of candidate i.
  std::vector<std::int32_t> v(table.data(), table.data() + table.size());
  write_npy(path, "<i4", {static_cast<std::size_t>(table.cols()), static_cast<std::size_t>(table.rows())}, v.data(),
            sizeof(std::int32_t) * v.size());
}

/// `--dense`: per cloud the preprocessed cloud, the FPS candidates and the
/// kNN tables of the learned backbone (docs/dump-format.md). False when a
/// cloud has too few points.
inline bool write_dense_pair(const std::string& dir, const Points3f& source, const Points3f& target, std::uint64_t seed,
                             const Preprocessor& sampler, const PipelineOptions& options, std::size_t candidates,
                             std::size_t local_k, std::size_t context_k, const Transform& T_gt) {
  const Points3f* raw[2] = {&source, &target};
  PreprocessResult pre[2];
  for (int c = 0; c < 2; ++c) {
    pre[c] = sampler(*raw[c], seed + static_cast<std::uint64_t>(c));
    if (pre[c].voxels < static_cast<Eigen::Index>(options.input.min_points) ||
        pre[c].points.cols() < static_cast<Eigen::Index>(std::max(candidates, local_k))) {
      return false;
    }
  }
  create_output_directories(dir);
  for (int c = 0; c < 2; ++c) {
    const std::string side = c == 0 ? "src" : "tgt";
    // The pipeline's dense cloud: the subset in its tree's leaf order.
    const std::unique_ptr<KdTree3f> tree = spatially_ordered_tree(std::move(pre[c].points));
    const BackboneGraph g = backbone_graph(tree->points(), *tree, candidates, local_k, context_k);
    write_npy_columns(dir + "/" + side + "_dense.npy", tree->points());
    std::vector<std::int32_t> cand(g.candidates.begin(), g.candidates.end());
    write_npy(dir + "/" + side + "_cand.npy", "<i4", {cand.size()}, cand.data(), sizeof(std::int32_t) * cand.size());
    write_indices(dir + "/" + side + "_local.npy", g.local);
    write_indices(dir + "/" + side + "_context.npy", g.context);
  }
  write_output_file(dir + "/dense.txt", "candidates " + std::to_string(candidates) + "\nlocal_k " + std::to_string(local_k) +
                                            "\ncontext_k " + std::to_string(context_k) + "\n");
  const Eigen::Matrix<double, 4, 4, Eigen::RowMajor> T_row = T_gt;
  write_npy(dir + "/T_target_source.npy", "<f8", {4, 4}, T_row.data(), sizeof(double) * 16);
  return true;
}

inline int cmd_dump(const std::vector<std::string>& argv) {
  const Args args(argv,
                  {"kitti", "seq", "interval", "pairs", "scans", "out", "levels", "copies", "augment-yaw", "augment-tilt",
                   "seed", "clusters", "name", "radius", "bgmm-distance", "ground-band", "weights", "detector-sigma-power", "candidates", "local-k",
                   "context-k"},
                  {"no-ground-mask", "dense"});
  if (!args.positional().empty()) throw usage_error("dump takes no positional argument, found '" + args.positional()[0] + "'");
  const std::vector<PairJob> jobs = pair_jobs(args);
  const std::string out = args.require("out");
  const int copies = static_cast<int>(args.integer("copies", 1, 1, 1000));
  const double yaw = args.real("augment-yaw", 0.0, 0.0, 180.0);
  const double tilt = args.real("augment-tilt", 0.0, 0.0, 90.0);
  const auto seed = static_cast<std::uint64_t>(args.integer("seed", 0, 0, 1LL << 62));
  const std::string name = args.get("name", "pair");
  std::vector<std::size_t> levels = parse_levels(args.get("levels", "256,512,1024"));

  PipelineOptions options;
  options.gmm.components = static_cast<int>(args.integer("clusters", 8, 1, 256));
  if (args.has("radius")) options.descriptor_radii = {radius_option(args)};
  // The coarse masks are the pipeline's: BGMM (eq. 2) and, unless
  // --no-ground-mask, not on the ground (features/ground.hpp).
  options.gmm.mask_ground = !args.flag("no-ground-mask");
  if (args.has("ground-band")) options.gmm.ground.band_m = static_cast<float>(args.real("ground-band", 1.5, 0.0, 100.0));
  Preprocessor sampler;
  SuperpointDetector<UniformWeights> detector;
  detector.sizes = levels;
  // --weights: a model (or a train_backbone.py export) with the learned
  // backbone; its superpoints and descriptors replace FPFH's.
  FpfhDescriptor fpfh;
  LearnedDescriptor learned;
  const bool use_learned = args.has("weights");
  if (use_learned) {
    const WeightsFile weights = WeightsFile::load(args.get("weights", ""));
    if (weights.get_string("descriptor_type", "fpfh") != LearnedDescriptor::type_name) {
      throw usage_error("--weights: " + weights.name() + " has no learned backbone (descriptor_type '" +
                        weights.get_string("descriptor_type", "fpfh") + "'); FPFH dumps need no weights");
    }
    learned.bind(weights);
    if (args.has("detector-sigma-power")) learned.detector_sigma_power = detector_sigma_power_option(args);
  } else if (args.has("detector-sigma-power")) {
    throw usage_error("--detector-sigma-power weights the learned detector; it needs --weights");
  }
  // --dense: the backbone's training input instead of superpoints.
  const bool dense = args.flag("dense");
  if (dense && use_learned) throw usage_error("--dense writes the backbone's input; it takes no --weights");
  const auto candidates = static_cast<std::size_t>(args.integer("candidates", 2048, 1, 1 << 20));
  const auto local_k = static_cast<std::size_t>(args.integer("local-k", 32, 1, 1024));
  const auto context_k = static_cast<std::size_t>(args.integer("context-k", 16, 1, 1024));
  BgmmFilter<MeanDistance> filter;
  filter.fitter.options.components = options.gmm.components;
  // Component distance of eq. 2: between means (the paper) or Bhattacharyya.
  const std::string distance = args.get("bgmm-distance", "mean");
  if (distance != "mean" && distance != "bhattacharyya") {
    throw usage_error("--bgmm-distance: expected 'mean' or 'bhattacharyya', found '" + distance + "'");
  }
  const bool bhattacharyya = distance == "bhattacharyya";
  BgmmFilter<BhattacharyyaDistance> shape_filter;
  shape_filter.fitter = filter.fitter;

  create_output_directories(out);
  Progress progress(jobs.size() * static_cast<std::size_t>(copies));
  std::mt19937_64 rng(seed);
  std::size_t written = 0, skipped = 0;
  for (const PairJob& job : jobs) {
    if (!job.error.empty()) throw io_error(job.error);
    const auto source = io::read_point_cloud(job.source_path, kScanPolicy);
    const auto target = io::read_point_cloud(job.target_path, kScanPolicy);
    for (int copy = 0; copy < copies; ++copy) {
      // Rotating the source about its sensor origin keeps the scan physically
      // valid; the ground truth absorbs the inverse rotation.
      Transform R_aug = Transform::Identity();
      if (yaw > 0.0 || tilt > 0.0) R_aug.topLeftCorner<3, 3>() = random_sensor_rotation(rng, yaw, tilt);
      const Points3f source_points = transform_points(R_aug, source.xyz);
      const Transform T_gt = job.T_target_source * inverse_rigid(R_aug);
      const std::uint64_t pair_seed = rng();
      char leaf[96];
      std::snprintf(leaf, sizeof leaf, "%s_%06zu_%06zu_%02d", name.c_str(), job.source, job.target, copy);
      const std::string dir = out + "/" + leaf;
      if (dense) {
        if (write_dense_pair(dir, source_points, target.xyz, pair_seed, sampler, options, candidates, local_k, context_k, T_gt)) {
          ++written;
        } else {
          ++skipped;
        }
        progress.advance();
        continue;
      }
      const auto describe = [&](const Points3f& raw, std::uint64_t cloud_seed) {
        return use_learned ? describe_cloud(raw, cloud_seed, sampler, detector, learned, options)
                           : describe_cloud(raw, cloud_seed, sampler, detector, fpfh, options);
      };
      const CloudFeatures s = describe(source_points, pair_seed);
      const CloudFeatures t = describe(target.xyz, pair_seed + 1);
      if (s.levels.empty() || t.levels.empty()) {
        ++skipped;
        progress.advance();
        continue;
      }
      OutlierFilterResult kept = bhattacharyya ? shape_filter.filter(s.levels[0].points, t.levels[0].points)
                                               : filter.filter(s.levels[0].points, t.levels[0].points);
      if (options.gmm.mask_ground) {
        const auto drop_ground = [&](const CloudFeatures& cloud, std::vector<bool>& mask) {
          const std::vector<bool> ground = coarse_ground(cloud, fpfh.normals, options.gmm.ground);
          for (std::size_t i = 0; i < mask.size(); ++i) mask[i] = mask[i] && !ground[i];
        };
        drop_ground(s, kept.source_mask);
        drop_ground(t, kept.target_mask);
      }
      create_output_directories(dir);
      std::string level_list;
      for (std::size_t l = 0; l < levels.size(); ++l) {
        const std::string level = "l" + std::to_string(l);
        level_list += level + " " + std::to_string(levels[l]) + "\n";
        write_level(dir, "src", level, s.levels[l]);
        write_level(dir, "tgt", level, t.levels[l]);
      }
      write_output_file(dir + "/levels.txt", level_list);
      write_mask(dir + "/src_l0_keep.npy", kept.source_mask);
      write_mask(dir + "/tgt_l0_keep.npy", kept.target_mask);
      const Eigen::Matrix<double, 4, 4, Eigen::RowMajor> T_row = T_gt;
      write_npy(dir + "/T_target_source.npy", "<f8", {4, 4}, T_row.data(), sizeof(double) * 16);
      ++written;
      progress.advance();
    }
  }
  progress.finish();
  std::fprintf(stderr, "dump: %zu pairs written to %s, %zu skipped (too few points)\n", written, out.c_str(), skipped);
  return written > 0 ? 0 : 1;
}

}  // namespace eadreg::cli
