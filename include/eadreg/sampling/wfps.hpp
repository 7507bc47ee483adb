#pragma once
// Weighted farthest-point sampling (WFPS), the detector of HRegNet that
// EADReg's §3.1 uses to pick superpoints.
//
// Semantics (HRegNet's; docs/detector.md): every point has an uncertainty σ ≥ 0
// and a weight w = 1/(σ + 1e-5) divided by the mean weight. The first pick is
// point 0 of the input (in the pipeline, the first of its tree's leaf order). Each point
// keeps d_i = min over picks p of w_i·‖x_i − x_p‖²; the next pick is the point
// with the largest d_i (lowest index on ties). With equal σ this is plain FPS.
//
// A picked point is never picked again. Duplicates of a picked point have
// d_i = 0, so they come only after every distinct position is taken; when all
// remaining d_i are 0 the lowest unpicked index is taken, so the loop always
// ends after `count` picks. Asking for more picks than points throws: eadreg
// never pads silently (the preprocess stage pads by repetition, on purpose).
//
// Weight policies say where σ comes from (docs/detector.md):
//   UniformWeights            plain FPS;
//   GeometricSaliencyWeights  σ = floor + planarity of the kNN neighbourhood;
//   GivenWeights              σ supplied by the caller (the hook for a learned
//                             uncertainty).
// A policy is any type with `Eigen::VectorXf sigma(const Points3f&) const`.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <type_traits>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

/// Plain FPS: every point has the same σ, so every weight is exactly 1.
struct UniformWeights {
  static constexpr bool is_uniform = true;
  Eigen::VectorXf sigma(const Points3f& points) const { return Eigen::VectorXf::Zero(points.cols()); }
};

/// σ given by the caller, one per point of the cloud that is sampled (for a
/// learned uncertainty, or any external score). σ must be finite and ≥ 0.
struct GivenWeights {
  Eigen::VectorXf sigma_per_point;
  Eigen::VectorXf sigma(const Points3f& points) const {
    if (sigma_per_point.size() != points.cols()) {
      throw invalid_argument("GivenWeights: " + std::to_string(sigma_per_point.size()) + " sigma values for " +
                             std::to_string(points.cols()) + " points");
    }
    return sigma_per_point;
  }
};

/// Geometric saliency: σ_i = floor + planarity_i, where planarity
/// (λ1 − λ0)/λ2 ∈ [0, 1] comes from the ascending covariance eigenvalues of
/// the `neighbours` nearest points. Flat ground and walls get σ ≈ floor + 1,
/// poles, edges, corners and clutter σ ≈ floor, so WFPS favours them; the
/// floor bounds the weight ratio to (1 + floor)/floor (5 by default) so that
/// coverage of the scene is kept. Points whose neighbours coincide count as
/// planar (least salient). Builds its own k-d tree: O(N log N + N·k).
struct GeometricSaliencyWeights {
  std::size_t neighbours = 16;
  float floor = 0.25f;
  int threads = 1;

  Eigen::VectorXf sigma(const Points3f& points) const {
    if (neighbours < 3) {
      throw invalid_argument("GeometricSaliencyWeights: neighbours must be >= 3, found " + std::to_string(neighbours));
    }
    if (!(floor > 0.0f) || !std::isfinite(floor)) {
      throw invalid_argument("GeometricSaliencyWeights: floor must be finite and > 0");
    }
    if (threads < 1) throw invalid_argument("GeometricSaliencyWeights: threads must be >= 1");
    const KdTree3f tree(points);
    const std::size_t k = std::min<std::size_t>(neighbours, static_cast<std::size_t>(points.cols()));
    Eigen::VectorXf sigma(points.cols());
#ifdef _OPENMP
#pragma omp parallel num_threads(threads)
#endif
    {
      std::vector<std::uint32_t> idx(k);
      std::vector<float> d2(k);
#ifdef _OPENMP
#pragma omp for schedule(static)
#endif
      for (Eigen::Index i = 0; i < points.cols(); ++i) {
        const Eigen::Vector3f q = points.col(i);
        const std::size_t n = tree.knn(q, k, idx.data(), d2.data());
        const LocalShape shape = local_shape(points, idx.data(), n, q);
        const Eigen::Vector3f& l = shape.eigenvalues;
        const float planarity = l(2) > 0.0f ? (l(1) - l(0)) / l(2) : 1.0f;
        sigma(i) = floor + std::clamp(planarity, 0.0f, 1.0f);
      }
    }
    return sigma;
  }
};

namespace detail {
template <typename P, typename = void>
struct is_uniform_policy : std::false_type {};
template <typename P>
struct is_uniform_policy<P, std::void_t<decltype(P::is_uniform)>> : std::bool_constant<P::is_uniform> {};
}  // namespace detail

/// HRegNet's weights: w = 1/(σ + 1e-5), divided by their mean.
inline Eigen::VectorXf wfps_weights_from_sigma(const Eigen::VectorXf& sigma) {
  if (sigma.size() == 0) throw invalid_argument("wfps_weights_from_sigma: no sigma values");
  for (Eigen::Index i = 0; i < sigma.size(); ++i) {
    if (!std::isfinite(sigma(i)) || sigma(i) < 0.0f) {
      throw invalid_argument("wfps_weights_from_sigma: sigma " + std::to_string(i) + " must be finite and >= 0, found " +
                             std::to_string(sigma(i)));
    }
  }
  Eigen::VectorXf w = (sigma.array() + 1e-5f).inverse().matrix();
  return w / w.mean();
}

namespace detail {

// d_i = min(d_i, w_i·‖x_i − last‖²) over one block; returns the block's
// largest d_i as its bit pattern. Non-negative floats order like their bits
// read as int32 (and -1, the "picked" mark, reads negative), and an int max
// vectorises without -ffast-math, where a float max does not.
template <bool Weighted, std::size_t B>
inline std::int32_t update_block(float* __restrict d, const float* __restrict x, const float* __restrict y,
                                 const float* __restrict z, const float* __restrict w, float lx, float ly, float lz) {
  std::int32_t best = std::numeric_limits<std::int32_t>::min();
  for (std::size_t i = 0; i < B; ++i) {
    const float dx = x[i] - lx, dy = y[i] - ly, dz = z[i] - lz;
    float candidate = dx * dx + dy * dy + dz * dz;
    if constexpr (Weighted) candidate *= w[i];
    const float updated = candidate < d[i] ? candidate : d[i];
    d[i] = updated;
    std::int32_t bits;
    std::memcpy(&bits, &updated, sizeof bits);
    best = bits > best ? bits : best;
  }
  return best;
}

// A point with its index, for ordering by copies instead of through indices.
struct BlockPoint {
  float xyz[3];
  std::uint32_t id;
};

// Orders points so that every run of B consecutive entries is a compact
// box: median splits along the longest axis, at multiples of B. Ties by
// index, so each block's set of points is fully determined.
inline void spatial_blocks(std::vector<BlockPoint>& p, std::size_t lo, std::size_t hi, std::size_t B) {
  if (hi - lo <= B) return;
  float mn[3] = {p[lo].xyz[0], p[lo].xyz[1], p[lo].xyz[2]}, mx[3] = {mn[0], mn[1], mn[2]};
  for (std::size_t i = lo + 1; i < hi; ++i) {
    for (int a = 0; a < 3; ++a) {
      mn[a] = std::min(mn[a], p[i].xyz[a]);
      mx[a] = std::max(mx[a], p[i].xyz[a]);
    }
  }
  int axis = 0;
  for (int a = 1; a < 3; ++a) {
    if (mx[a] - mn[a] > mx[axis] - mn[axis]) axis = a;
  }
  const std::size_t mid = lo + ((hi - lo + B - 1) / B / 2) * B;
  std::nth_element(p.begin() + static_cast<std::ptrdiff_t>(lo), p.begin() + static_cast<std::ptrdiff_t>(mid),
                   p.begin() + static_cast<std::ptrdiff_t>(hi), [axis](const BlockPoint& a, const BlockPoint& b) {
                     return a.xyz[axis] < b.xyz[axis] || (a.xyz[axis] == b.xyz[axis] && a.id < b.id);
                   });
  spatial_blocks(p, lo, mid, B);
  spatial_blocks(p, mid, hi, B);
}

// The O(N·M) core on SoA arrays padded to whole blocks of B points that are
// close in space. Per block it keeps the box, the smallest weight and the
// largest d_i. A block whose box is so far from the new pick that
// w_min·dist² cannot go below its largest d_i cannot change: it is skipped
// (after the first few dozen picks, most blocks are). The bound carries a
// 1e-5 margin against rounding, so the result equals the plain loop
// exactly. Finding the next pick costs N/B + B instead of N; ties go to
// the lowest original index.
template <bool Weighted>
inline std::vector<std::uint32_t> farthest_point_core(const Points3f& points, const float* weights,
                                                      std::size_t count, bool spatially_ordered) {
  constexpr std::size_t B = 128;
  const std::size_t n = static_cast<std::size_t>(points.cols());
  const std::size_t blocks = (n + B - 1) / B;
  const std::size_t padded = blocks * B;
  std::vector<BlockPoint> ordered(n);
  for (std::size_t i = 0; i < n; ++i) {
    const auto c = static_cast<Eigen::Index>(i);
    ordered[i] = {{points(0, c), points(1, c), points(2, c)}, static_cast<std::uint32_t>(i)};
  }
  if (!spatially_ordered) spatial_blocks(ordered, 0, n, B);

  // Padding entries look like already picked points (d = -1): never chosen.
  std::vector<float> x(padded, 0.0f), y(padded, 0.0f), z(padded, 0.0f), w(Weighted ? padded : 0, 0.0f);
  std::vector<float> dist(padded, -1.0f);
  std::vector<std::uint32_t> id(padded, std::numeric_limits<std::uint32_t>::max());
  std::size_t last = 0;  // HRegNet: the first pick is point 0 (its position in `order`)
  for (std::size_t j = 0; j < n; ++j) {
    x[j] = ordered[j].xyz[0];
    y[j] = ordered[j].xyz[1];
    z[j] = ordered[j].xyz[2];
    if constexpr (Weighted) w[j] = weights[ordered[j].id];
    dist[j] = std::numeric_limits<float>::max();
    id[j] = ordered[j].id;
    if (ordered[j].id == 0) last = j;
  }
  std::vector<float> box(6 * blocks), min_weight(blocks, 1.0f);
  std::vector<std::int32_t> block_max(blocks);
  for (std::size_t b = 0; b < blocks; ++b) {
    const std::size_t o = b * B, e = std::min(n, o + B);
    float* bx = box.data() + 6 * b;
    bx[0] = bx[3] = x[o];
    bx[1] = bx[4] = y[o];
    bx[2] = bx[5] = z[o];
    for (std::size_t j = o; j < e; ++j) {
      bx[0] = std::min(bx[0], x[j]);
      bx[1] = std::min(bx[1], y[j]);
      bx[2] = std::min(bx[2], z[j]);
      bx[3] = std::max(bx[3], x[j]);
      bx[4] = std::max(bx[4], y[j]);
      bx[5] = std::max(bx[5], z[j]);
      if constexpr (Weighted) min_weight[b] = j == o ? w[j] : std::min(min_weight[b], w[j]);
    }
    const float big = std::numeric_limits<float>::max();
    std::memcpy(&block_max[b], &big, sizeof big);
  }

  std::vector<std::uint32_t> picks;
  picks.reserve(count);
  for (std::size_t m = 0; m < count; ++m) {
    picks.push_back(id[last]);
    dist[last] = -1.0f;  // min(-1, d >= 0) keeps it below every unpicked point
    if (m + 1 == count) break;
    const float lx = x[last], ly = y[last], lz = z[last];
    const std::size_t last_block = last / B;
    for (std::size_t b = 0; b < blocks; ++b) {
      if (b != last_block) {  // the pick's own block must drop its mark into block_max
        const float* bx = box.data() + 6 * b;
        const float gx = std::max({bx[0] - lx, 0.0f, lx - bx[3]});
        const float gy = std::max({bx[1] - ly, 0.0f, ly - bx[4]});
        const float gz = std::max({bx[2] - lz, 0.0f, lz - bx[5]});
        const float bound = min_weight[b] * (gx * gx + gy * gy + gz * gz) * (1.0f - 1e-5f);
        float current;
        std::memcpy(&current, &block_max[b], sizeof current);
        if (bound >= current) continue;
      }
      const std::size_t o = b * B;
      block_max[b] = update_block<Weighted, B>(dist.data() + o, x.data() + o, y.data() + o, z.data() + o,
                                               Weighted ? w.data() + o : nullptr, lx, ly, lz);
    }
    std::int32_t best_bits = block_max[0];
    for (std::size_t b = 1; b < blocks; ++b) best_bits = std::max(best_bits, block_max[b]);
    float best;
    std::memcpy(&best, &best_bits, sizeof best);
    std::uint32_t best_id = std::numeric_limits<std::uint32_t>::max();
    for (std::size_t b = 0; b < blocks; ++b) {  // usually one block holds the maximum
      if (block_max[b] != best_bits) continue;
      for (std::size_t j = b * B; j < (b + 1) * B; ++j) {
        if (dist[j] == best && id[j] < best_id) {
          best_id = id[j];
          last = j;
        }
      }
    }
  }
  return picks;
}

}  // namespace detail

/// How the points given to weighted_farthest_point_sampling() are ordered.
/// The picks are the same either way. `spatial`: runs of consecutive points
/// are compact, as in a k-d tree's leaf order (the pipeline's dense clouds,
/// spatially_ordered_tree), so they serve as the blocks without sorting
/// the points into blocks first (~40% less time for 16384 points).
enum class PointOrder { any, spatial };

/// WFPS with final weights w (already normalised; nullptr = all 1, plain
/// FPS). Returns `count` distinct indices into `points`, first = 0.
inline std::vector<std::uint32_t> weighted_farthest_point_sampling(const Points3f& points, const Eigen::VectorXf* weights,
                                                                   std::size_t count, PointOrder order = PointOrder::any) {
  require_finite_cloud(points, 1, "weighted_farthest_point_sampling");
  if (count == 0) throw invalid_argument("weighted_farthest_point_sampling: count must be >= 1");
  if (count > static_cast<std::size_t>(points.cols())) {
    throw invalid_argument("weighted_farthest_point_sampling: asked for " + std::to_string(count) + " picks from " +
                           std::to_string(points.cols()) +
                           " points; eadreg does not pad (pad the cloud first, or ask for fewer)");
  }
  if (points.cols() > static_cast<Eigen::Index>(std::numeric_limits<std::uint32_t>::max())) {
    throw invalid_argument("weighted_farthest_point_sampling: more than 2^32-1 points");
  }
  const bool spatial = order == PointOrder::spatial;
  if (weights == nullptr) return detail::farthest_point_core<false>(points, nullptr, count, spatial);
  if (weights->size() != points.cols()) {
    throw invalid_argument("weighted_farthest_point_sampling: " + std::to_string(weights->size()) + " weights for " +
                           std::to_string(points.cols()) + " points");
  }
  for (Eigen::Index i = 0; i < weights->size(); ++i) {
    if (!std::isfinite((*weights)(i)) || !((*weights)(i) > 0.0f)) {
      throw invalid_argument("weighted_farthest_point_sampling: weight " + std::to_string(i) +
                             " must be finite and > 0, found " + std::to_string((*weights)(i)));
    }
  }
  return detail::farthest_point_core<true>(points, weights->data(), count, spatial);
}

/// The detector as a policy-based stage: `Wfps<GeometricSaliencyWeights>{}`
/// or `Wfps<GivenWeights>{{sigma}}`.
template <class WeightPolicy = UniformWeights>
struct Wfps {
  WeightPolicy weights{};

  static constexpr bool uniform = detail::is_uniform_policy<WeightPolicy>::value;

  /// σ of every point, from the policy (zeros for UniformWeights).
  Eigen::VectorXf sigma(const Points3f& points) const { return weights.sigma(points); }

  /// `count` indices into `points`, in pick order.
  std::vector<std::uint32_t> operator()(const Points3f& points, std::size_t count) const {
    require_finite_cloud(points, 1, "Wfps");
    if constexpr (uniform) {
      return weighted_farthest_point_sampling(points, nullptr, count);
    } else {
      return sample_with_sigma(points, sigma(points), count);
    }
  }

  /// Same, with σ already known for `points` (the nested superpoint levels
  /// reuse the dense σ at the picked indices).
  std::vector<std::uint32_t> sample_with_sigma(const Points3f& points, const Eigen::VectorXf& sigma_per_point,
                                               std::size_t count) const {
    if constexpr (uniform) {
      return weighted_farthest_point_sampling(points, nullptr, count);
    } else {
      if (sigma_per_point.size() != points.cols()) {
        throw invalid_argument("Wfps: " + std::to_string(sigma_per_point.size()) + " sigma values for " +
                               std::to_string(points.cols()) + " points");
      }
      const Eigen::VectorXf w = wfps_weights_from_sigma(sigma_per_point);
      return weighted_farthest_point_sampling(points, &w, count);
    }
  }
};

}  // namespace eadreg
