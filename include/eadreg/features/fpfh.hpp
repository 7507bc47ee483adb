#pragma once
// Fast Point Feature Histograms (Rusu et al., ICRA 2009), 33-d, at arbitrary
// query positions (the superpoints) from the dense cloud's neighbourhoods,
// following Open3D's compute_fpfh_feature conventions so that the two agree:
//
// - pair features (f0, f1, f2) of a centre (p1, n1) and a neighbour (p2, n2)
//   in the Darboux frame, with Open3D's choice of source point (the one whose
//   normal makes the smaller angle with the line joining them) and its
//   degenerate cases (zero features when the line is parallel to n1);
// - 11 bins each: f0 = atan2 angle over [−π, π], f1 and f2 over [−1, 1];
// - SPFH(p): each pair adds 100/n, so each sub-histogram sums to 100;
// - FPFH(q) = SPFH(q) + Σ_k SPFH(p_k)/‖p_k − q‖², each of the three summed
//   sub-histograms rescaled to 100 first (Open3D weights by the inverse
//   *squared* distance; Rusu's paper writes 1/ω_k with ω_k a distance). So a
//   raw FPFH has sub-histograms summing to 200.
//
// One deliberate difference: neighbours that coincide with the centre are
// skipped in SPFH as well (Open3D skips only the first search result, the
// query itself, and counts other duplicates as zero pair features). Without
// duplicate points the two are identical. Pair features are computed in
// double, as Open3D does, so that bin edges fall the same way.
//
// FpfhDescriptor is the descriptor policy the pipeline calls (interface in
// docs/detector.md): normals by PCA (features/normals.hpp), computed only
// where needed; uncertainty from features/uncertainty.hpp.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/transform.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/features/uncertainty.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

/// What a descriptor policy returns for one level: D x M descriptors (one
/// per superpoint column) and M uncertainties, every one > 0.
struct DescriptorSet {
  Descriptors descriptors;
  Eigen::VectorXf uncertainty;
};

namespace detail {
template <typename P, typename = void>
struct has_static_dimension : std::false_type {};
template <typename P>
struct has_static_dimension<P, std::void_t<decltype(P::dimension)>> : std::true_type {};
}  // namespace detail

/// Descriptor length of a descriptor policy, whether it is known at compile
/// time (`static constexpr int dimension`) or at run time (`int dimension() const`).
template <class DescriptorPolicy>
int descriptor_dimension(const DescriptorPolicy& policy) {
  if constexpr (detail::has_static_dimension<DescriptorPolicy>::value &&
                !std::is_member_function_pointer_v<decltype(&DescriptorPolicy::dimension)>) {
    (void)policy;
    return DescriptorPolicy::dimension;
  } else {
    return policy.dimension();
  }
}

/// Options of the FPFH computation itself.
struct FpfhOptions {
  Neighbourhood neighbourhood{1.5f, 0};  ///< Open3D's search param (radius; max_nn, 0 = Radius)
  /// A query with fewer neighbours than this (coincident points not counted)
  /// gets an all-zero descriptor. 1 reproduces Open3D.
  std::size_t min_neighbours = 1;
  bool l2_normalize = false;  ///< unit columns (for learning); raw = Open3D's 0-200 scale
};

/// Per-query facts that the FPFH computation learns on the way.
struct FpfhQueryInfo {
  std::size_t neighbours = 0;  ///< non-coincident dense neighbours used
  bool empty = true;           ///< fewer than min_neighbours: descriptor is zero
  LocalShape shape;            ///< PCA of the FPFH neighbourhood (for the uncertainty)
};

namespace detail {

constexpr int fpfh_bins = 11;
constexpr int fpfh_dimension = 33;

// Bin of the angle atan2(y, x) among 11 equal sectors of [−π, π], without
// the atan2: the angle is past the sector edge θ_k exactly when
// cos θ_k·y − sin θ_k·x ≥ 0, which is monotone in k within a half-plane.
// It agrees with floor(11·(atan2(y, x) + π)/(2π)) (clamped, as Open3D) up
// to rounding right at an edge, including atan2's signed-zero cases.
inline int angle_bin(double y, double x) {
  struct Edges {
    double c[fpfh_bins], s[fpfh_bins];
    Edges() {
      constexpr double pi = detail::kPi;
      for (int k = 0; k < fpfh_bins; ++k) {
        c[k] = std::cos(-pi + 2.0 * pi * k / fpfh_bins);
        s[k] = std::sin(-pi + 2.0 * pi * k / fpfh_bins);
      }
    }
  };
  static const Edges edges;
  if (y == 0.0 && x == 0.0) return std::signbit(x) ? (std::signbit(y) ? 0 : fpfh_bins - 1) : fpfh_bins / 2;  // atan2(±0, ±0)
  int bin;
  int k;
  int end;
  if (std::signbit(y)) {  // angle in [−π, 0]: edges 1..5
    bin = 0;
    k = 1;
    end = 6;
  } else {  // angle in [0, π]: edges 6..10
    bin = 5;
    k = 6;
    end = fpfh_bins;
  }
  for (; k < end; ++k) bin += edges.c[k] * y - edges.s[k] * x >= 0.0 ? 1 : 0;
  return bin;
}

// Bin indices of one pair (Open3D's ComputePairFeatures and its binning).
inline void fpfh_pair_bins(const Eigen::Vector3d& p1, const Eigen::Vector3d& n1, const Eigen::Vector3d& p2,
                           const Eigen::Vector3d& n2, int bins[3]) {
  Eigen::Vector3d dp = p2 - p1;
  const double d = dp.norm();
  auto clamp_bin = [](double x) {
    const int b = static_cast<int>(std::floor(x));
    return b < 0 ? 0 : (b >= fpfh_bins ? fpfh_bins - 1 : b);
  };
  if (d != 0.0) {
    const double inv_d = 1.0 / d;
    const double a1 = n1.dot(dp) * inv_d, a2 = n2.dot(dp) * inv_d;
    // Open3D swaps when acos|a1| > acos|a2|; acos is NaN above 1, so no swap then.
    const bool swap = std::abs(a1) <= 1.0 && std::abs(a2) <= 1.0 && std::abs(a1) < std::abs(a2);
    const Eigen::Vector3d& u = swap ? n2 : n1;
    const Eigen::Vector3d& other = swap ? n1 : n2;
    if (swap) dp = -dp;
    const double angle = swap ? -a2 : a1;
    const Eigen::Vector3d v = dp.cross(u);  // not normalised: only its direction matters
    const double vn = v.norm();
    if (vn != 0.0) {
      const double v_other = v.dot(other);
      // f0 = atan2(w·n2, u·n2) with w = u × v/|v|: scaling both arguments by
      // |v| > 0 keeps the angle, so no division is needed for its bin.
      bins[0] = angle_bin(u.cross(v).dot(other), u.dot(other) * vn);
      bins[1] = clamp_bin(11 * (v_other / vn + 1.0) * 0.5);
      bins[2] = clamp_bin(11 * (angle + 1.0) * 0.5);
      return;
    }
  }
  // Open3D's zero pair features: the middle bin of each sub-histogram.
  bins[0] = bins[1] = bins[2] = fpfh_bins / 2;
}

// SPFH of a centre over the listed neighbours (coincident ones skipped).
template <class NormalOf>
void spfh(const Points3f& points, const Eigen::Vector3f& centre, const Eigen::Vector3f& centre_normal,
          const std::uint32_t* idx, std::size_t n, NormalOf&& normal_of, double out[fpfh_dimension]) {
  for (int j = 0; j < fpfh_dimension; ++j) out[j] = 0.0;
  const Eigen::Vector3d p1 = centre.cast<double>(), n1 = centre_normal.cast<double>();
  std::size_t used = 0;
  for (std::size_t k = 0; k < n; ++k) used += points.col(idx[k]) != centre ? 1 : 0;
  if (used == 0) return;
  const double increment = 100.0 / static_cast<double>(used);
  for (std::size_t k = 0; k < n; ++k) {
    if (points.col(idx[k]) == centre) continue;
    int bins[3];
    fpfh_pair_bins(p1, n1, points.col(idx[k]).cast<double>(), normal_of(idx[k]).template cast<double>(), bins);
    out[bins[0]] += increment;
    out[fpfh_bins + bins[1]] += increment;
    out[2 * fpfh_bins + bins[2]] += increment;
  }
}

// Normals given for every dense point.
struct GivenNormals {
  const Points3f& normals;
  Eigen::Vector3f operator()(std::uint32_t i) const { return normals.col(i); }
};

// Normals computed on first use and kept: only the points an FPFH touches.
class LazyNormals {
 public:
  LazyNormals(const KdTree3f& tree, const NormalOptions& options)
      : tree_(tree),
        hash_(tree.points(), options.neighbourhood.radius),
        options_(options),
        normals_(3, tree.size()),
        done_(static_cast<std::size_t>(tree.size()), 0) {}
  Eigen::Vector3f operator()(std::uint32_t i) {
    if (!done_[i]) {
      const Eigen::Vector3f p = tree_.points().col(i);
      const std::size_t n = hash_.gather(p, options_.neighbourhood, idx_, d2_);
      normals_.col(i) = local_shape(tree_.points(), idx_.data(), n, p, options_.viewpoint).normal;
      done_[i] = 1;
    }
    return normals_.col(i);
  }
  /// Normal at an arbitrary position (not cached).
  Eigen::Vector3f at(const Eigen::Vector3f& position) {
    const std::size_t n = hash_.gather(position, options_.neighbourhood, idx_, d2_);
    return local_shape(tree_.points(), idx_.data(), n, position, options_.viewpoint).normal;
  }

 private:
  const KdTree3f& tree_;
  SpatialHash hash_;
  NormalOptions options_;
  Points3f normals_;
  std::vector<std::uint8_t> done_;
  std::vector<std::uint32_t> idx_;
  std::vector<float> d2_;
};

// SPFH of dense points, computed once per neighbourhood and kept, so that
// levels with the same FPFH radius share them (compute_levels).
struct SpfhCache {
  Neighbourhood neighbourhood{0.0f, 0};
  std::unique_ptr<SpatialHash> hash;
  std::vector<std::int32_t> slot;  // per dense point: its SPFH's index in `data`, or -1
  std::vector<float> data;         // 33 per computed SPFH

  void prepare(const Points3f& points, const Neighbourhood& wanted) {
    if (hash && wanted.radius == neighbourhood.radius && wanted.max_neighbours == neighbourhood.max_neighbours &&
        slot.size() == static_cast<std::size_t>(points.cols())) {
      return;
    }
    neighbourhood = wanted;
    hash = std::make_unique<SpatialHash>(points, wanted.radius);
    slot.assign(static_cast<std::size_t>(points.cols()), -1);
    data.clear();
  }
};

// FPFH at every query.
template <class NormalOf>
Descriptors fpfh_engine(const KdTree3f& tree, NormalOf& normal_of, const Points3f& queries,
                        const Points3f& query_normals, const FpfhOptions& options, std::vector<FpfhQueryInfo>* info,
                        SpfhCache& cache) {
  const Points3f& points = tree.points();
  cache.prepare(points, options.neighbourhood);
  const SpatialHash& hash = *cache.hash;
  std::vector<std::int32_t>& slot = cache.slot;
  std::vector<float>& spfh_cache = cache.data;
  Descriptors out = Descriptors::Zero(fpfh_dimension, queries.cols());
  if (info) info->assign(static_cast<std::size_t>(queries.cols()), FpfhQueryInfo{});
  std::vector<std::uint32_t> q_idx, p_idx;
  std::vector<float> q_d2, p_d2;
  double centre_hist[fpfh_dimension], hist[fpfh_dimension];
  for (Eigen::Index j = 0; j < queries.cols(); ++j) {
    const Eigen::Vector3f q = queries.col(j);
    const std::size_t n = hash.gather(q, options.neighbourhood, q_idx, q_d2);
    std::size_t used = 0;
    for (std::size_t k = 0; k < n; ++k) used += points.col(q_idx[k]) != q ? 1 : 0;
    if (info) {
      FpfhQueryInfo& qi = (*info)[static_cast<std::size_t>(j)];
      qi.neighbours = used;
      qi.empty = used < options.min_neighbours || used == 0;
      qi.shape = local_shape(points, q_idx.data(), n, q);
    }
    if (used < options.min_neighbours || used == 0) continue;

    // Neighbours' SPFH, weighted by 1/‖p_k − q‖² (double, as Open3D).
    for (int b = 0; b < fpfh_dimension; ++b) hist[b] = 0.0;
    double sums[3] = {0.0, 0.0, 0.0};
    const Eigen::Vector3d qd = q.cast<double>();
    for (std::size_t k = 0; k < n; ++k) {
      const std::uint32_t p = q_idx[k];
      const double dist2 = (points.col(p).cast<double>() - qd).squaredNorm();
      if (dist2 == 0.0) continue;
      const double weight = 1.0 / dist2;
      if (slot[p] < 0) {
        const Eigen::Vector3f pp = points.col(p);
        const std::size_t m = hash.gather(pp, options.neighbourhood, p_idx, p_d2);
        spfh(points, pp, normal_of(p), p_idx.data(), m, normal_of, centre_hist);
        slot[p] = static_cast<std::int32_t>(spfh_cache.size() / fpfh_dimension);
        for (int b = 0; b < fpfh_dimension; ++b) spfh_cache.push_back(static_cast<float>(centre_hist[b]));
      }
      const float* s = spfh_cache.data() + static_cast<std::size_t>(slot[p]) * fpfh_dimension;
      for (int b = 0; b < fpfh_dimension; ++b) {
        const double value = static_cast<double>(s[b]) * weight;
        hist[b] += value;
        sums[b / fpfh_bins] += value;
      }
    }
    for (double& s : sums) s = s != 0.0 ? 100.0 / s : 0.0;
    spfh(points, q, query_normals.col(j), q_idx.data(), n, normal_of, centre_hist);
    for (int b = 0; b < fpfh_dimension; ++b) {
      out(b, j) = static_cast<float>(hist[b] * sums[b / fpfh_bins] + centre_hist[b]);
    }
    if (options.l2_normalize) {
      const float norm = out.col(j).norm();
      if (norm > 0.0f) out.col(j) /= norm;
    }
  }
  return out;
}

inline void require_fpfh_options(const FpfhOptions& options, const std::string& what) {
  require_valid_neighbourhood(options.neighbourhood, what);
}

}  // namespace detail

/// FPFH (33 x M) at `queries` whose normals are `query_normals`, from the
/// dense cloud of `tree` with `dense_normals` (3 x N, unit). `info`, when
/// given, receives per-query neighbour counts and shapes.
inline Descriptors compute_fpfh(const KdTree3f& tree, const Points3f& dense_normals, const Points3f& queries,
                                const Points3f& query_normals, const FpfhOptions& options = {},
                                std::vector<FpfhQueryInfo>* info = nullptr) {
  detail::require_fpfh_options(options, "compute_fpfh");
  if (dense_normals.cols() != tree.size()) {
    throw invalid_argument("compute_fpfh: " + std::to_string(dense_normals.cols()) + " normals for " +
                           std::to_string(tree.size()) + " dense points");
  }
  if (query_normals.cols() != queries.cols()) {
    throw invalid_argument("compute_fpfh: " + std::to_string(query_normals.cols()) + " query normals for " +
                           std::to_string(queries.cols()) + " queries");
  }
  require_finite_cloud(dense_normals, 0, "compute_fpfh (dense normals)");
  require_finite_cloud(queries, 0, "compute_fpfh (queries)");
  require_finite_cloud(query_normals, 0, "compute_fpfh (query normals)");
  detail::GivenNormals normal_of{dense_normals};
  detail::SpfhCache cache;
  return detail::fpfh_engine(tree, normal_of, queries, query_normals, options, info, cache);
}

/// Open3D's compute_fpfh_feature: FPFH at every point of the tree's cloud.
inline Descriptors compute_fpfh(const KdTree3f& tree, const Points3f& normals, const FpfhOptions& options = {}) {
  return compute_fpfh(tree, normals, tree.points(), normals, options);
}

/// Descriptor policy: FPFH at the superpoints of one level, with normals by
/// PCA (computed only for the dense points the histograms touch) and the
/// geometric uncertainty of each superpoint's FPFH neighbourhood. A
/// superpoint with fewer than `min_neighbours` neighbours gets a zero
/// descriptor and the uncertainty's maximum.
struct FpfhDescriptor {
  static constexpr int dimension = detail::fpfh_dimension;
  static constexpr const char* type_name = "fpfh";  ///< the model's descriptor_type

  NormalOptions normals{};            ///< 1 m, 32 nearest, facing the sensor at the origin
  std::size_t max_neighbours = 0;     ///< cap of the FPFH neighbourhood (0 = every point within radius)
  std::size_t min_neighbours = 3;
  bool l2_normalize = true;           ///< the pipeline learns on unit descriptors
  GeometricUncertainty uncertainty{};

  /// Descriptors of one level's superpoints with the FPFH radius of that level.
  DescriptorSet compute(const Points3f& dense, const KdTree3f& tree, const Points3f& superpoints, float radius) const {
    validate(dense, tree);
    detail::LazyNormals normal_of(tree, normals);
    detail::SpfhCache cache;
    return compute_level(tree, normal_of, cache, superpoints, radius);
  }

  /// Every level at once (`radii[l]` for `superpoints[l]`); the dense normals
  /// are computed once and shared, which is cheaper than one compute() per level.
  std::vector<DescriptorSet> compute_levels(const Points3f& dense, const KdTree3f& tree,
                                            const std::vector<Points3f>& superpoints, const std::vector<float>& radii) const {
    validate(dense, tree);
    if (superpoints.size() != radii.size()) {
      throw invalid_argument("FpfhDescriptor::compute_levels: " + std::to_string(superpoints.size()) + " levels but " +
                             std::to_string(radii.size()) + " radii");
    }
    detail::LazyNormals normal_of(tree, normals);
    detail::SpfhCache cache;  // reused while consecutive levels share a radius
    std::vector<DescriptorSet> out;
    out.reserve(superpoints.size());
    for (std::size_t l = 0; l < superpoints.size(); ++l) {
      out.push_back(compute_level(tree, normal_of, cache, superpoints[l], radii[l]));
    }
    return out;
  }

 private:
  void validate(const Points3f& dense, const KdTree3f& tree) const {
    if (dense.cols() != tree.size()) {
      throw invalid_argument("FpfhDescriptor: the tree holds " + std::to_string(tree.size()) +
                             " points but the dense cloud " + std::to_string(dense.cols()));
    }
    require_valid_neighbourhood(normals.neighbourhood, "FpfhDescriptor (normals)");
    if (!normals.viewpoint.allFinite()) throw invalid_argument("FpfhDescriptor: viewpoint is not finite");
    if (min_neighbours == 0) throw invalid_argument("FpfhDescriptor: min_neighbours must be >= 1");
    uncertainty.validate();
  }

  DescriptorSet compute_level(const KdTree3f& tree, detail::LazyNormals& normal_of, detail::SpfhCache& cache,
                              const Points3f& superpoints, float radius) const {
    require_finite_cloud(superpoints, 1, "FpfhDescriptor (superpoints)");
    FpfhOptions options;
    options.neighbourhood = {radius, max_neighbours};
    options.min_neighbours = min_neighbours;
    options.l2_normalize = l2_normalize;
    detail::require_fpfh_options(options, "FpfhDescriptor");
    Points3f query_normals(3, superpoints.cols());
    for (Eigen::Index j = 0; j < superpoints.cols(); ++j) query_normals.col(j) = normal_of.at(superpoints.col(j));
    std::vector<FpfhQueryInfo> info;
    DescriptorSet result;
    result.descriptors = detail::fpfh_engine(tree, normal_of, superpoints, query_normals, options, &info, cache);
    result.uncertainty.resize(superpoints.cols());
    for (Eigen::Index j = 0; j < superpoints.cols(); ++j) {
      const FpfhQueryInfo& qi = info[static_cast<std::size_t>(j)];
      result.uncertainty(j) = qi.empty ? uncertainty.maximum() : uncertainty(qi.shape);
    }
    return result;
  }
};

}  // namespace eadreg
