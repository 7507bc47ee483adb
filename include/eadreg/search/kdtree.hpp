#pragma once
// 3D kNN and radius search over a 3xN float cloud, backed by nanoflann.
#include <algorithm>
#include <cstdint>
#include <cmath>
#include <limits>
#include <memory>
#include <numeric>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nanoflann.hpp>

#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"

namespace eadreg {

namespace detail {

// Column indices of `points` sorted by the cubic cell (edge `cell`) they lie
// in, cells in lexicographic order (each index clamped to +-2^20 cells);
// ties keep the column order.
inline std::vector<Eigen::Index> spatial_order(const Points3f& points, float cell) {
  const auto n = static_cast<std::size_t>(points.cols());
  constexpr double half = double(std::int64_t{1} << 20);
  // One packed key per point: 21 bits per axis, x most significant.
  std::vector<std::pair<std::uint64_t, Eigen::Index>> keyed(n);
  for (std::size_t i = 0; i < n; ++i) {
    std::uint64_t key = 0;
    for (int a = 0; a < 3; ++a) {
      const double c = std::floor(static_cast<double>(points(a, static_cast<Eigen::Index>(i))) / cell);
      key = (key << 21) | static_cast<std::uint64_t>(std::clamp(c, -half, half - 1.0) + half);
    }
    keyed[i] = {key, static_cast<Eigen::Index>(i)};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<Eigen::Index> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = keyed[i].second;
  return order;
}

}  // namespace detail

/// k-d tree over a 3xN cloud. It keeps its own copy of the points, so it can
/// outlive the matrix it was built from. Queries are const and thread-safe.
class KdTree3f {
 public:
  explicit KdTree3f(Points3f points, std::size_t leaf_size = 16)
      : adaptor_(std::make_unique<Adaptor>(Adaptor{std::move(points)})) {
    require_finite_cloud(adaptor_->points, 1, "KdTree3f");
    // The index keeps a reference to the adaptor; both live on the heap so
    // that moving the tree does not leave the index dangling. nanoflann's
    // constructor builds the index.
    index_ = std::make_unique<Index>(3, *adaptor_, nanoflann::KDTreeSingleIndexAdaptorParams(leaf_size));
  }

  const Points3f& points() const { return adaptor_->points; }
  Eigen::Index size() const { return adaptor_->points.cols(); }

  /// Stores the points in the order of the tree's leaves, a spatial order
  /// (points near in space are mostly near in memory, so a walk through
  /// them queries one part of a tree after another), and returns the old
  /// index of each new one. Queries report the new indices afterwards. The
  /// tree itself is unchanged: its leaves cover the same points.
  std::vector<std::uint32_t> reorder_by_leaves() {
    // nanoflann's leaves are ranges of vAcc; storing the points in vAcc's
    // order makes vAcc the identity.
    std::vector<std::uint32_t> old_of_new(index_->vAcc.begin(), index_->vAcc.end());
    adaptor_->points = Points3f(adaptor_->points(Eigen::all, old_of_new));
    std::iota(index_->vAcc.begin(), index_->vAcc.end(), std::uint32_t{0});
    leaf_order_ = true;
    return old_of_new;
  }
  /// Whether reorder_by_leaves() has stored the points in leaf order.
  bool in_leaf_order() const { return leaf_order_; }

  /// k nearest neighbours of `query`, nearest first. Fewer than k are
  /// returned only when the tree holds fewer than k points. Throws
  /// invalid_argument for a NaN or infinite query.
  std::size_t knn(const Eigen::Vector3f& query, std::size_t k, std::uint32_t* indices,
                  float* squared_distances) const {
    require_finite_query(query, "KdTree3f::knn");
    return index_->knnSearch(query.data(), k, indices, squared_distances);
  }

  /// Index of the nearest point and its squared distance.
  std::pair<std::uint32_t, float> nearest(const Eigen::Vector3f& query) const {
    require_finite_query(query, "KdTree3f::nearest");
    std::uint32_t index = 0;
    float squared_distance = 0.0f;
    index_->knnSearch(query.data(), 1, &index, &squared_distance);
    return {index, squared_distance};
  }

  /// The nearest point with squared distance <= `max_squared_distance`
  /// (finite, >= 0) to `query`, as {index, squared distance}, or nothing. The
  /// same point as nearest() when that one is within the bound, found
  /// without visiting subtrees beyond it.
  std::optional<std::pair<std::uint32_t, float>> nearest_within(const Eigen::Vector3f& query,
                                                                 float max_squared_distance) const {
    if (!std::isfinite(max_squared_distance) || max_squared_distance < 0.0f) {
      throw invalid_argument("KdTree3f::nearest_within: the bound must be finite and >= 0, found " +
                             std::to_string(max_squared_distance));
    }
    require_finite_query(query, "KdTree3f::nearest_within");
    std::uint32_t index = 0;
    float squared_distance = 0.0f;
    // The result set keeps distances strictly below its bound.
    const float bound = std::nextafter(max_squared_distance, std::numeric_limits<float>::infinity());
    NearestWithin result(&index, &squared_distance, 1, bound);
    index_->findNeighbors(result, query.data(), nanoflann::SearchParams());
    if (result.size() == 0) return std::nullopt;
    return std::make_pair(index, squared_distance);
  }

  /// kNN for every column of `queries`: k x M index and squared-distance
  /// matrices (column j answers query j). Requires k <= size() and finite
  /// queries. `query_order`, when given, is a permutation of the columns to
  /// run the queries in (a spatial walk the caller knows); the answers are
  /// the same in any order.
  void knn_batch(const Points3f& queries, std::size_t k, Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic>& indices,
                 Eigen::MatrixXf& squared_distances, const std::vector<Eigen::Index>* query_order = nullptr) const {
    if (k == 0 || static_cast<Eigen::Index>(k) > size()) {
      throw invalid_argument("KdTree3f::knn_batch: k=" + std::to_string(k) + " must be in [1, " +
                             std::to_string(size()) + "]");
    }
    const auto kk = static_cast<Eigen::Index>(k);
    indices.resize(kk, queries.cols());
    squared_distances.resize(kk, queries.cols());
    for (Eigen::Index j = 0; j < queries.cols(); ++j) {
      if (!queries.col(j).allFinite()) {
        throw invalid_argument("KdTree3f::knn_batch: query " + std::to_string(j) + " has a NaN or infinite coordinate");
      }
    }
    if (query_order != nullptr) {
      std::vector<bool> seen(static_cast<std::size_t>(queries.cols()), false);
      bool permutation = query_order->size() == seen.size();
      for (std::size_t i = 0; permutation && i < query_order->size(); ++i) {
        const Eigen::Index j = (*query_order)[i];
        permutation = j >= 0 && j < queries.cols() && !seen[static_cast<std::size_t>(j)];
        if (permutation) seen[static_cast<std::size_t>(j)] = true;
      }
      if (!permutation) {
        throw invalid_argument("KdTree3f::knn_batch: the query order is not a permutation of the " +
                               std::to_string(queries.cols()) + " queries");
      }
    }
    // Queries in the order of 1 m cells walk the same part of the tree one
    // after another (~10% faster for FPS-ordered queries); each column's
    // answer depends on its query alone.
    std::vector<Eigen::Index> cells;
    if (query_order == nullptr) cells = detail::spatial_order(queries, 1.0f);
    for (const Eigen::Index j : query_order != nullptr ? *query_order : cells) {
      index_->knnSearch(queries.col(j).data(), k, indices.col(j).data(), squared_distances.col(j).data());
    }
  }

  /// The k nearest neighbours of `query` strictly closer than `radius` (not
  /// squared), nearest first: the same points as knn() cut at the radius,
  /// but the radius bounds the search from the start, so far subtrees are
  /// never visited. Returns the count (<= k). The radius must be finite and
  /// >= 0, the query finite.
  std::size_t knn_within(const Eigen::Vector3f& query, std::size_t k, float radius, std::uint32_t* indices,
                         float* squared_distances) const {
    if (!std::isfinite(radius) || radius < 0.0f) {
      throw invalid_argument("KdTree3f::knn_within: radius must be finite and >= 0, found " + std::to_string(radius));
    }
    require_finite_query(query, "KdTree3f::knn_within");
    NearestWithin result(indices, squared_distances, k, radius * radius);
    if (k > 0) index_->findNeighbors(result, query.data(), nanoflann::SearchParams());
    return result.size();
  }

  /// All points strictly closer than `radius` (not squared) to `query`,
  /// nearest first (radius 0 finds nothing). The radius must be finite and
  /// >= 0, the query finite.
  std::vector<std::pair<std::uint32_t, float>> radius(const Eigen::Vector3f& query, float radius) const {
    // A NaN radius would make every comparison false and return nothing,
    // an infinite one the whole cloud: both are caller bugs.
    if (!std::isfinite(radius) || radius < 0.0f) {
      throw invalid_argument("KdTree3f::radius: radius must be finite and >= 0, found " + std::to_string(radius));
    }
    require_finite_query(query, "KdTree3f::radius");
    std::vector<std::pair<std::uint32_t, float>> found;
    index_->radiusSearch(query.data(), radius * radius, found, nanoflann::SearchParams(32, 0.0f, true));
    return found;
  }

 private:
  // nanoflann has no notion of NaN: a NaN query descends arbitrarily and
  // returns garbage neighbours.
  static void require_finite_query(const Eigen::Vector3f& query, const char* what) {
    if (!query.allFinite()) throw invalid_argument(std::string(what) + ": query has a NaN or infinite coordinate");
  }

  // nanoflann result set: the k nearest with squared distance < bound, kept
  // sorted (insertion, as nanoflann's KNNResultSet). worstDist() is the bound
  // until k are found, which prunes the search to the radius.
  class NearestWithin {
   public:
    using DistanceType = float;
    using IndexType = std::uint32_t;
    NearestWithin(std::uint32_t* indices, float* distances, std::size_t k, float bound)
        : indices_(indices), distances_(distances), k_(k), bound_(bound) {}
    std::size_t size() const { return count_; }
    bool full() const { return count_ == k_; }
    float worstDist() const { return count_ < k_ ? bound_ : distances_[k_ - 1]; }
    bool addPoint(float distance, std::uint32_t index) {
      if (!(distance < worstDist())) return true;
      std::size_t i = count_ < k_ ? count_++ : k_ - 1;
      for (; i > 0 && distances_[i - 1] > distance; --i) {
        distances_[i] = distances_[i - 1];
        indices_[i] = indices_[i - 1];
      }
      distances_[i] = distance;
      indices_[i] = index;
      return true;
    }

   private:
    std::uint32_t* indices_;
    float* distances_;
    std::size_t k_, count_ = 0;
    float bound_;
  };

  struct Adaptor {
    Points3f points;
    std::size_t kdtree_get_point_count() const { return static_cast<std::size_t>(points.cols()); }
    float kdtree_get_pt(std::size_t i, std::size_t dim) const {
      return points(static_cast<Eigen::Index>(dim), static_cast<Eigen::Index>(i));
    }
    template <class Box>
    bool kdtree_get_bbox(Box&) const { return false; }
  };
  using Index = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Adaptor>, Adaptor, 3,
                                                    std::uint32_t>;
  std::unique_ptr<Adaptor> adaptor_;
  std::unique_ptr<Index> index_;
  bool leaf_order_ = false;
};

}  // namespace eadreg
