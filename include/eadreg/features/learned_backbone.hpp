#pragma once
// LearnedDescriptor: the learned detector/descriptor policy beside
// FpfhDescriptor (docs/detector.md). It picks M candidates by plain FPS,
// runs the backbone (nn/backbone_net.hpp) on them, and detects the
// superpoints of every level by weighted FPS over the candidates with
// w = 1/(σ^p + 1e-5) (paper §3.1 has p = 1); a superpoint's descriptor is
// its candidate's and its u (eq. 5) is σ.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <numeric>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/features/fpfh.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/nn/backbone_net.hpp"
#include "eadreg/nn/weights_file.hpp"
#include "eadreg/sampling/superpoints.hpp"
#include "eadreg/sampling/wfps.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

/// Candidates by plain FPS and their neighbour tables. kNN and FPS are
/// rotation invariant, so training may rotate whole clouds without
/// recomputing them (`eadreg dump --dense`). `tree` holds `dense` in its
/// order (its indices are dense's); a tree in leaf order (the pipeline's,
/// spatially_ordered_tree) gives the same candidates faster.
inline BackboneGraph backbone_graph(const Points3f& dense, const KdTree3f& tree, std::size_t candidates, std::size_t local_k,
                                    std::size_t context_k) {
  if (dense.cols() != tree.size()) {
    throw invalid_argument("backbone_graph: the tree holds " + std::to_string(tree.size()) + " points but the dense cloud " +
                           std::to_string(dense.cols()));
  }
  if (candidates > static_cast<std::size_t>(dense.cols()) || local_k > static_cast<std::size_t>(dense.cols())) {
    throw invalid_argument("backbone_graph: " + std::to_string(candidates) + " candidates and " + std::to_string(local_k) +
                           " local neighbours need at least as many points, the dense cloud has " +
                           std::to_string(dense.cols()));
  }
  if (context_k > candidates || context_k == 0 || local_k == 0) {
    throw invalid_argument("backbone_graph: need 1 <= context_k (" + std::to_string(context_k) + ") <= candidates (" +
                           std::to_string(candidates) + ") and local_k >= 1");
  }
  BackboneGraph g;
  g.candidates = weighted_farthest_point_sampling(dense, nullptr, candidates,
                                                  tree.in_leaf_order() ? PointOrder::spatial : PointOrder::any);
  const auto m = static_cast<Eigen::Index>(candidates);
  g.candidate_points.resize(3, m);
  for (Eigen::Index i = 0; i < m; ++i) g.candidate_points.col(i) = dense.col(g.candidates[static_cast<std::size_t>(i)]);
  // A spatial walk through the candidates (FPS order jumps across the
  // scene): in a leaf-ordered tree, the dense cloud's own order. Both
  // searches below run along it; their answers do not depend on it.
  std::vector<Eigen::Index> walk;
  if (tree.in_leaf_order()) {
    walk.resize(candidates);
    std::iota(walk.begin(), walk.end(), Eigen::Index{0});
    std::sort(walk.begin(), walk.end(), [&g](Eigen::Index a, Eigen::Index b) {
      return g.candidates[static_cast<std::size_t>(a)] < g.candidates[static_cast<std::size_t>(b)];
    });
  } else {
    walk = detail::spatial_order(g.candidate_points, 1.0f);
  }
  tree.knn_batch(g.candidate_points, local_k, g.local, g.local_squared_distances, &walk);
  // The candidates' own tree, built on them in walk order and queried in
  // it (~13% faster to build and to query); its indices are walk positions.
  const KdTree3f candidate_tree(Points3f(g.candidate_points(Eigen::all, walk)));
  g.context.resize(static_cast<Eigen::Index>(context_k), m);
  std::vector<std::uint32_t> near(context_k);
  std::vector<float> near_d2(context_k);
  for (Eigen::Index i = 0; i < m; ++i) {
    candidate_tree.knn(candidate_tree.points().col(i), context_k, near.data(), near_d2.data());
    const Eigen::Index candidate = walk[static_cast<std::size_t>(i)];
    for (std::size_t r = 0; r < context_k; ++r) {
      g.context(static_cast<Eigen::Index>(r), candidate) = static_cast<std::uint32_t>(walk[near[r]]);
    }
  }
  return g;
}

/// Superpoints of every level with their descriptors, as describe_cloud()
/// stores them (pipeline/pipeline.hpp).
struct DetectedLevels {
  std::vector<SuperpointLevel> levels;  ///< indices into the dense cloud
  std::vector<DescriptorSet> sets;      ///< descriptors D x N and u = σ per level
  /// The first level's superpoints' nearest dense points from the graph
  /// (k_local x N, nearest first) and their squared distances: the ground
  /// mask's normals need no search of their own (normals_from_knn).
  NeighbourTable coarse_knn;
  Eigen::MatrixXf coarse_knn_squared_distances;
  double detector_ms = 0, descriptor_ms = 0;
};

struct LearnedDescriptor {
  static constexpr const char* type_name = "learned";

  std::shared_ptr<const BackboneNet> net;
  NormalOptions normals{};  ///< the ground mask's normals only (features/ground.hpp)
  /// p of the detector's w = 1/(σ^p + 1e-5). A larger p keeps the
  /// superpoints where σ, the expected distance to a partner in the other
  /// scan, is small (docs/detector.md). bind() sets the model's.
  float detector_sigma_power = 1.0f;

  /// Builds the network from a model's `backbone.*` tensors and reads its
  /// `detector_sigma_power` (1, the paper's weights, when absent).
  void bind(const WeightsFile& weights) {
    net = std::make_shared<const BackboneNet>(BackboneNet::from_weights(weights));
    detector_sigma_power = static_cast<float>(weights.get_float("detector_sigma_power", 1.0));
    require_valid_sigma_power(detector_sigma_power, weights.name());
  }
  int dimension() const { return static_cast<int>(require_net().dimension()); }

  /// Throws invalid_argument unless 0 < p <= 16 (a larger p only drives
  /// more σ^p below the 1e-5 floor, where the weights saturate).
  static void require_valid_sigma_power(float p, const std::string& where) {
    if (!(p > 0.0f && p <= 16.0f)) {
      throw invalid_argument(where + ": detector_sigma_power must be in (0, 16], found " + std::to_string(p));
    }
  }

  /// Candidates, backbone and σ-weighted FPS for levels of `sizes`
  /// superpoints (coarse first; nested as SuperpointDetector nests them).
  DetectedLevels detect_and_describe(const Points3f& dense, const KdTree3f& tree, const std::vector<std::size_t>& sizes) const {
    using clock = std::chrono::steady_clock;
    const BackboneNet& n = require_net();
    require_valid_sigma_power(detector_sigma_power, "LearnedDescriptor");
    const auto t0 = clock::now();
    const BackboneGraph graph = backbone_graph(dense, tree, n.candidates(), n.local_k(), n.context_k());
    const auto t1 = clock::now();
    const BackboneOutput out = n.forward(dense, graph);
    const auto t2 = clock::now();
    SuperpointDetector<GivenWeights> detector;
    detector.sizes = sizes;
    detector.wfps.weights.sigma_per_point =
        detector_sigma_power == 1.0f ? out.sigma : Eigen::VectorXf(out.sigma.array().pow(detector_sigma_power));
    std::vector<SuperpointLevel> picked = detector(graph.candidate_points);
    DetectedLevels d;
    if (!picked.empty()) {
      const std::vector<std::uint32_t>& coarse = picked.front().indices;  // into the candidates
      d.coarse_knn = graph.local(Eigen::all, coarse);
      d.coarse_knn_squared_distances = graph.local_squared_distances(Eigen::all, coarse);
    }
    for (SuperpointLevel& level : picked) {
      DescriptorSet set;
      set.descriptors.resize(out.descriptors.rows(), static_cast<Eigen::Index>(level.indices.size()));
      set.uncertainty.resize(static_cast<Eigen::Index>(level.indices.size()));
      for (std::size_t j = 0; j < level.indices.size(); ++j) {
        const auto i = static_cast<Eigen::Index>(level.indices[j]);  // into the candidates
        set.descriptors.col(static_cast<Eigen::Index>(j)) = out.descriptors.col(i);
        set.uncertainty(static_cast<Eigen::Index>(j)) = out.sigma(i);
        level.indices[j] = graph.candidates[level.indices[j]];
      }
      d.sets.push_back(std::move(set));
    }
    d.levels = std::move(picked);
    const auto ms = [](clock::time_point a, clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
    d.descriptor_ms = ms(t1, t2);
    d.detector_ms = ms(t0, t1) + ms(t2, clock::now());
    return d;
  }

 private:
  const BackboneNet& require_net() const {
    if (!net) throw invalid_argument("LearnedDescriptor: no backbone loaded (bind() it to a model with backbone.* tensors)");
    return *net;
  }
};

}  // namespace eadreg
