// Geometry-core benchmarks: voxel grid on a 120k-point scan, k-d tree build
// and 16-NN on 16384 points, weighted SVD (eq. 9) on 1024 correspondences,
// and descriptor kNN (K=8) by Eigen brute force vs a nanoflann k-d tree.
// The alternatives the library does not use (sorted voxel keys, descriptor
// k-d tree) live here so that the choice stays measured; see bench/README.md.
//
// Set EADREG_BENCH_KITTI_BIN=/path/to/NNNNNN.bin to add the voxel grid on a
// real KITTI scan.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <random>
#include <utility>
#include <vector>

#include <benchmark/benchmark.h>
#include <nanoflann.hpp>

#include <eadreg/core/transform.hpp>
#include <eadreg/sampling/random_subset.hpp>
#include <eadreg/sampling/voxel_grid.hpp>
#include <eadreg/search/feature_knn.hpp>
#include <eadreg/search/kdtree.hpp>
#include <eadreg/solver/robust_kabsch.hpp>
#include <eadreg/solver/weighted_kabsch.hpp>

namespace {

// ---------------------------------------------------------------- scan ----
// A spinning 64-beam LiDAR 1.73 m above the road in a street canyon: ground,
// building fronts on both sides, cross streets' end walls, parked cars and
// poles, all as boxes. Rays are cast until `n` hit within 80 m, so density
// falls with range as in a real scan.
struct Box {
  Eigen::Vector3f lo, hi;
};

// Distance along the unit ray to its entry into the box (slab method), or
// infinity when it misses.
float ray_box(const Eigen::Vector3f& origin, const Eigen::Vector3f& direction, const Box& box) {
  float t_near = 0.0f, t_far = std::numeric_limits<float>::infinity();
  for (int a = 0; a < 3; ++a) {
    const float inv = 1.0f / direction(a);
    float t1 = (box.lo(a) - origin(a)) * inv, t2 = (box.hi(a) - origin(a)) * inv;
    if (t1 > t2) std::swap(t1, t2);
    t_near = std::max(t_near, t1);
    t_far = std::min(t_far, t2);
  }
  return t_near <= t_far ? t_near : std::numeric_limits<float>::infinity();
}

eadreg::Points3f simulated_scan(Eigen::Index n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  std::normal_distribution<float> noise(0.0f, 0.02f);
  std::vector<Box> scene = {
      {{-200, -200, -1}, {200, 200, 0}},     // ground
      {{-200, 11, 0}, {200, 12, 15}},        // building fronts, left
      {{-200, -9, 0}, {-8, -8, 12}},         // right, before a cross street
      {{6, -9, 0}, {200, -8, 12}},           // right, after it
      {{-8, -60, 0}, {-7, -9, 10}},          // cross street walls
      {{5, -60, 0}, {6, -9, 10}},            //
      {{70, -9, 0}, {71, 11, 20}},           // end of the street
      {{-55, -9, 0}, {-54, 11, 20}},         //
  };
  for (int car = 0; car < 14; ++car) {  // parked cars along both kerbs
    const float x = -50.0f + 8.5f * static_cast<float>(car) + 2.0f * unit(rng);
    const float y = car % 2 == 0 ? 8.0f : -7.5f;
    scene.push_back({{x, y, 0.2f}, {x + 4.2f, y + 1.8f, 1.5f}});
  }
  for (int pole = 0; pole < 10; ++pole) {
    const float x = -45.0f + 11.0f * static_cast<float>(pole);
    scene.push_back({{x, 10.0f, 0}, {x + 0.3f, 10.3f, 6}});
  }
  const Eigen::Vector3f sensor(0.0f, 0.0f, 1.73f);
  eadreg::Points3f points(3, n);
  Eigen::Index hits = 0;
  while (hits < n) {
    // HDL-64-like: 64 beams from +2° to -24.8°.
    const float beam = static_cast<float>(static_cast<int>(unit(rng) * 64.0f));
    const float elevation = (2.0f - beam * (26.8f / 63.0f)) * 3.14159265f / 180.0f;
    const float azimuth = unit(rng) * 2.0f * 3.14159265f;
    const Eigen::Vector3f direction(std::cos(elevation) * std::cos(azimuth), std::cos(elevation) * std::sin(azimuth),
                                    std::sin(elevation));
    float range = std::numeric_limits<float>::infinity();
    for (const Box& box : scene) range = std::min(range, ray_box(sensor, direction, box));
    if (range > 80.0f) continue;
    points.col(hits++) = sensor + (range + noise(rng)) * direction;
  }
  return points;
}

const eadreg::Points3f& scan_120k() {
  static const eadreg::Points3f scan = simulated_scan(120000, 1);
  return scan;
}

// The dense cloud the pipeline works on: voxel 0.3 m, 16384 points.
const eadreg::Points3f& dense_16384(std::uint64_t seed) {
  static const eadreg::Points3f a = eadreg::random_subset(eadreg::voxel_downsample(scan_120k()), 16384, 1).points;
  static const eadreg::Points3f b = eadreg::random_subset(eadreg::voxel_downsample(simulated_scan(120000, 2)), 16384, 2).points;
  return seed == 1 ? a : b;
}

// ---------------------------------------------------------- voxel grid ----
void BM_VoxelGrid(benchmark::State& state) {
  const auto mode = state.range(0) == 0 ? eadreg::VoxelMode::first : eadreg::VoxelMode::centroid;
  const eadreg::Points3f& scan = scan_120k();
  std::size_t voxels = 0;
  for (auto _ : state) {
    auto result = eadreg::voxel_grid(scan, {0.3, mode});
    voxels = result.first_indices.size();
    benchmark::DoNotOptimize(result.points.data());
  }
  state.counters["points"] = static_cast<double>(scan.cols());
  state.counters["voxels"] = static_cast<double>(voxels);
}
BENCHMARK(BM_VoxelGrid)->Arg(0)->Arg(1)->ArgName("centroid")->Unit(benchmark::kMillisecond);

// The alternative to the hash map: sort (key, index) pairs, then order the
// groups by first appearance. Same output as mode `first`.
std::vector<std::uint32_t> voxel_first_by_sorting(const eadreg::Points3f& points, double voxel) {
  const Eigen::Vector3f lo = points.rowwise().minCoeff();
  std::int64_t base[3];
  for (int a = 0; a < 3; ++a) base[a] = static_cast<std::int64_t>(std::floor(static_cast<double>(lo(a)) / voxel));
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed(static_cast<std::size_t>(points.cols()));
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    std::uint64_t key = 0;
    for (int a = 0; a < 3; ++a) {
      key |= static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(static_cast<double>(points(a, i)) / voxel)) -
                                        base[a])
             << (21 * a);
    }
    keyed[static_cast<std::size_t>(i)] = {key, static_cast<std::uint32_t>(i)};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<std::uint32_t> first;
  for (std::size_t i = 0; i < keyed.size(); ++i) {
    if (i == 0 || keyed[i].first != keyed[i - 1].first) first.push_back(keyed[i].second);
  }
  std::sort(first.begin(), first.end());
  return first;
}

void BM_VoxelGridSortedKeys(benchmark::State& state) {
  const eadreg::Points3f& scan = scan_120k();
  if (voxel_first_by_sorting(scan, 0.3) != eadreg::voxel_grid(scan).first_indices) {
    state.SkipWithError("sorted-key voxel grid disagrees with eadreg::voxel_grid");
    return;
  }
  for (auto _ : state) {
    auto first = voxel_first_by_sorting(scan, 0.3);
    benchmark::DoNotOptimize(first.data());
  }
}
BENCHMARK(BM_VoxelGridSortedKeys)->Unit(benchmark::kMillisecond);

// Optional: a real scan, when EADREG_BENCH_KITTI_BIN names a KITTI .bin file.
eadreg::Points3f read_kitti_bin(const char* path) {
  std::ifstream file(path, std::ios::binary | std::ios::ate);
  if (!file) return eadreg::Points3f(3, 0);
  const auto bytes = static_cast<std::size_t>(file.tellg());
  std::vector<float> values(bytes / sizeof(float));
  file.seekg(0);
  file.read(reinterpret_cast<char*>(values.data()), static_cast<std::streamsize>(values.size() * sizeof(float)));
  const Eigen::Index n = static_cast<Eigen::Index>(values.size() / 4);
  return Eigen::Map<const Eigen::Matrix<float, 4, Eigen::Dynamic>>(values.data(), 4, n).topRows<3>();
}

void BM_VoxelGridKitti(benchmark::State& state, const eadreg::Points3f& scan) {
  std::size_t voxels = 0;
  for (auto _ : state) {
    auto result = eadreg::voxel_grid(scan);
    voxels = result.first_indices.size();
    benchmark::DoNotOptimize(result.points.data());
  }
  state.counters["points"] = static_cast<double>(scan.cols());
  state.counters["voxels"] = static_cast<double>(voxels);
}

void BM_VoxelGridSortedKeysKitti(benchmark::State& state, const eadreg::Points3f& scan) {
  for (auto _ : state) {
    auto first = voxel_first_by_sorting(scan, 0.3);
    benchmark::DoNotOptimize(first.data());
  }
}

// -------------------------------------------------------------- k-d tree ----
void BM_KdTreeBuild(benchmark::State& state) {
  const eadreg::Points3f& points = dense_16384(1);
  for (auto _ : state) {
    eadreg::KdTree3f tree(points);
    benchmark::DoNotOptimize(&tree);
  }
}
BENCHMARK(BM_KdTreeBuild)->Unit(benchmark::kMillisecond);

// One nanoflann build over the same points, for comparison with KdTree3f
// (whose constructor copies the points and builds the index).
struct ColumnAdaptor {
  const Eigen::MatrixXf* data;  // D x N, one point per column
  std::size_t kdtree_get_point_count() const { return static_cast<std::size_t>(data->cols()); }
  float kdtree_get_pt(std::size_t i, std::size_t d) const {
    return (*data)(static_cast<Eigen::Index>(d), static_cast<Eigen::Index>(i));
  }
  template <class Box>
  bool kdtree_get_bbox(Box&) const { return false; }
};

void BM_NanoflannBuild3d(benchmark::State& state) {
  const Eigen::MatrixXf points = dense_16384(1);
  const ColumnAdaptor adaptor{&points};
  using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, ColumnAdaptor>, ColumnAdaptor,
                                                   3, std::uint32_t>;
  for (auto _ : state) {
    Tree tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(16));
    benchmark::DoNotOptimize(&tree);
  }
}
BENCHMARK(BM_NanoflannBuild3d)->Unit(benchmark::kMillisecond);

void BM_KdTreeKnn16(benchmark::State& state) {
  const eadreg::KdTree3f tree(dense_16384(1));
  const eadreg::Points3f& queries = dense_16384(2);
  Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic> indices;
  Eigen::MatrixXf distances;
  for (auto _ : state) {
    tree.knn_batch(queries, 16, indices, distances);
    benchmark::DoNotOptimize(indices.data());
  }
  state.counters["queries"] = static_cast<double>(queries.cols());
}
BENCHMARK(BM_KdTreeKnn16)->Unit(benchmark::kMillisecond);

// -------------------------------------------------------- weighted SVD ----
// Arguments: correspondences, Geman-McClure re-weightings (0: eq. 9 alone;
// 3: the fine stage's last solve, fine.final_solve).
void BM_WeightedKabsch(benchmark::State& state) {
  const Eigen::Index n = state.range(0);
  const eadreg::RobustKabschOptions reweighting{static_cast<int>(state.range(1)), 0.3};
  std::mt19937_64 rng(3);
  const eadreg::Transform T = eadreg::random_rigid_transform(rng, 10.0, 5.0);
  const eadreg::Points3f source = dense_16384(1).leftCols(n);
  eadreg::Points3f target = eadreg::transform_points(T, source);
  std::normal_distribution<float> noise(0.0f, 0.05f);
  std::uniform_real_distribution<float> weight(0.0f, 1.0f);
  Eigen::VectorXf w(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    target.col(i) += Eigen::Vector3f(noise(rng), noise(rng), noise(rng));
    w(i) = weight(rng);
  }
  for (auto _ : state) {
    auto result = eadreg::robust_weighted_kabsch(source, target, w, reweighting);
    benchmark::DoNotOptimize(result.T_target_source.data());
  }
}
BENCHMARK(BM_WeightedKabsch)->Args({1024, 0})->Args({1024, 3})->Unit(benchmark::kMicrosecond);

// ------------------------------------------------------- descriptor kNN ----
// FPFH-like descriptors (D = 33: three 11-bin histograms, each summing to
// 100): points of a scan share a few dozen local shapes, so descriptors
// cluster around per-shape means (75% shape, 25% the point's own). Such
// low intrinsic dimension is the k-d tree's good case. Other D (learned
// descriptors) are the same mixture, L2-normalised.
eadreg::Descriptors fpfh_like(Eigen::Index dim, Eigen::Index n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::gamma_distribution<float> gamma(0.5f, 1.0f);
  const auto random_descriptor = [&]() {
    Eigen::VectorXf d(dim);
    for (Eigen::Index i = 0; i < dim; ++i) d(i) = gamma(rng) + 1e-3f;
    if (dim == 33) {
      for (Eigen::Index h = 0; h < 33; h += 11) d.segment(h, 11) *= 100.0f / d.segment(h, 11).sum();
    } else {
      d.normalize();
    }
    return d;
  };
  std::vector<Eigen::VectorXf> shapes;
  for (int s = 0; s < 24; ++s) shapes.push_back(random_descriptor());
  std::uniform_int_distribution<std::size_t> shape(0, shapes.size() - 1);
  eadreg::Descriptors d(dim, n);
  for (Eigen::Index c = 0; c < n; ++c) d.col(c) = 0.75f * shapes[shape(rng)] + 0.25f * random_descriptor();
  return d;
}

const eadreg::Descriptors& descriptors(Eigen::Index dim, Eigen::Index n, int which) {
  static std::vector<std::pair<std::vector<Eigen::Index>, eadreg::Descriptors>> cache;
  for (const auto& entry : cache) {
    if (entry.first == std::vector<Eigen::Index>{dim, n, which}) return entry.second;
  }
  cache.emplace_back(std::vector<Eigen::Index>{dim, n, which}, fpfh_like(dim, n, static_cast<std::uint64_t>(100 * n + which)));
  return cache.back().second;
}

using DescriptorTree =
    nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Adaptor<float, ColumnAdaptor>, ColumnAdaptor, -1, std::uint32_t>;

eadreg::KnnResult tree_knn(const DescriptorTree& tree, const eadreg::Descriptors& queries, std::size_t k) {
  eadreg::KnnResult result;
  const auto kk = static_cast<Eigen::Index>(k);
  result.indices.resize(kk, queries.cols());
  result.squared_distances.resize(kk, queries.cols());
  for (Eigen::Index j = 0; j < queries.cols(); ++j) {
    tree.knnSearch(queries.col(j).data(), k, result.indices.col(j).data(), result.squared_distances.col(j).data());
  }
  return result;
}

constexpr std::size_t kDescriptorK = 8;

void BM_FeatureKnnBruteForce(benchmark::State& state) {
  const eadreg::Descriptors& source = descriptors(state.range(0), state.range(1), 0);
  const eadreg::Descriptors& target = descriptors(state.range(0), state.range(1), 1);
  for (auto _ : state) {
    auto result = eadreg::feature_knn(source, target, kDescriptorK);
    benchmark::DoNotOptimize(result.indices.data());
  }
}

// Build + query: descriptors change with every scan, so a tree is built per pair.
void BM_FeatureKnnKdTree(benchmark::State& state) {
  const eadreg::Descriptors& source = descriptors(state.range(0), state.range(1), 0);
  const eadreg::Descriptors& target = descriptors(state.range(0), state.range(1), 1);
  const ColumnAdaptor adaptor{&target};
  {
    // Both methods must find the same neighbours (by distance).
    const DescriptorTree tree(static_cast<std::size_t>(target.rows()), adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(10));
    const auto by_tree = tree_knn(tree, source, kDescriptorK);
    const auto by_product = eadreg::feature_knn(source, target, kDescriptorK);
    const float scale = 1e-3f * target.colwise().squaredNorm().maxCoeff();
    if ((by_tree.squared_distances - by_product.squared_distances).cwiseAbs().maxCoeff() > scale) {
      state.SkipWithError("k-d tree and brute force disagree");
      return;
    }
  }
  for (auto _ : state) {
    const DescriptorTree tree(static_cast<std::size_t>(target.rows()), adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(10));
    auto result = tree_knn(tree, source, kDescriptorK);
    benchmark::DoNotOptimize(result.indices.data());
  }
}

// Query only, tree built once outside the loop (its best case).
void BM_FeatureKnnKdTreeQueryOnly(benchmark::State& state) {
  const eadreg::Descriptors& source = descriptors(state.range(0), state.range(1), 0);
  const eadreg::Descriptors& target = descriptors(state.range(0), state.range(1), 1);
  const ColumnAdaptor adaptor{&target};
  const DescriptorTree tree(static_cast<std::size_t>(target.rows()), adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  for (auto _ : state) {
    auto result = tree_knn(tree, source, kDescriptorK);
    benchmark::DoNotOptimize(result.indices.data());
  }
}

// Args: {D, N}; N source descriptors against N target descriptors.
void descriptor_sizes(benchmark::internal::Benchmark* b) {
  b->ArgNames({"D", "N"});
  for (long n : {256, 512, 1024}) b->Args({33, n});
  b->Args({256, 256});  // HRegNet's coarse level: 256 superpoints, 256-dim descriptors
  b->Unit(benchmark::kMicrosecond);
}
BENCHMARK(BM_FeatureKnnBruteForce)->Apply(descriptor_sizes);
BENCHMARK(BM_FeatureKnnKdTree)->Apply(descriptor_sizes);
BENCHMARK(BM_FeatureKnnKdTreeQueryOnly)->Apply(descriptor_sizes);

}  // namespace

int main(int argc, char** argv) {
  static eadreg::Points3f kitti;
  if (const char* path = std::getenv("EADREG_BENCH_KITTI_BIN")) {
    kitti = read_kitti_bin(path);
    if (kitti.cols() > 0 && kitti.allFinite()) {
      benchmark::RegisterBenchmark("BM_VoxelGridKitti", BM_VoxelGridKitti, kitti)->Unit(benchmark::kMillisecond);
      benchmark::RegisterBenchmark("BM_VoxelGridSortedKeysKitti", BM_VoxelGridSortedKeysKitti, kitti)
          ->Unit(benchmark::kMillisecond);
    }
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
