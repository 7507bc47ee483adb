// Detector and descriptor benchmarks at the pipeline's default sizes: WFPS
// 16384 -> 1024/512/256, the nested superpoint levels, PCA normals on 16384
// points, FPFH at 256/512/1024 superpoints from 16384 dense points, and the
// geometric uncertainty. The input is a simulated 64-beam scan of a street
// (ground rings, building fronts, parked cars, poles; ranges to 70 m) after a
// 0.3 m voxel grid and a random subset of 16384, like the preprocess stage.
//
// Set EADREG_BENCH_KITTI_BIN=/path/to/NNNNNN.bin to run the same on a real
// KITTI scan instead. Medians: bench/README.md.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>

#include <eadreg/features/fpfh.hpp>
#include <eadreg/features/learned_backbone.hpp>
#include <eadreg/features/normals.hpp>
#include <eadreg/features/uncertainty.hpp>
#include <eadreg/sampling/random_subset.hpp>
#include <eadreg/sampling/superpoints.hpp>
#include <eadreg/sampling/voxel_grid.hpp>
#include <eadreg/sampling/wfps.hpp>

namespace {

struct Box {
  Eigen::Vector3f lo, hi;
};
struct Pole {
  float x, y, radius, top;
};

// Entry distance of a unit ray from the origin into a box (slab method).
float hit_box(const Eigen::Vector3f& dir, const Box& b) {
  float t0 = 0.0f, t1 = std::numeric_limits<float>::max();
  for (int a = 0; a < 3; ++a) {
    if (std::abs(dir(a)) < 1e-9f) {
      if (0.0f < b.lo(a) || 0.0f > b.hi(a)) return -1.0f;
      continue;
    }
    float ta = b.lo(a) / dir(a), tb = b.hi(a) / dir(a);
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  return t0 <= t1 && t0 > 0.0f ? t0 : -1.0f;
}

// Distance to a vertical cylinder (outer surface only).
float hit_pole(const Eigen::Vector3f& dir, const Pole& p, float ground) {
  const float a = dir.x() * dir.x() + dir.y() * dir.y();
  if (a < 1e-12f) return -1.0f;
  const float b = -2.0f * (dir.x() * p.x + dir.y() * p.y);
  const float c = p.x * p.x + p.y * p.y - p.radius * p.radius;
  const float disc = b * b - 4.0f * a * c;
  if (disc < 0.0f) return -1.0f;
  const float t = (-b - std::sqrt(disc)) / (2.0f * a);
  const float z = t * dir.z();
  return t > 0.0f && z > ground && z < p.top ? t : -1.0f;
}

// One sweep of a 64-beam sensor (elevation +2° to -24.8°, 0.2° azimuth
// steps) 1.73 m above the road, with 2 cm range noise; sensor frame.
eadreg::Points3f simulated_scan(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::normal_distribution<float> noise(0.0f, 0.02f);
  const float ground = -1.73f, max_range = 70.0f;
  std::vector<Box> boxes;
  for (int side : {-1, 1}) {  // building fronts with gaps for cross streets
    for (float x = -70.0f; x < 70.0f;) {
      const float length = 8.0f + 20.0f * u(rng);
      const float depth = static_cast<float>(side) * (13.0f + 8.0f * u(rng));
      boxes.push_back({{x, std::min(depth, depth + 10.0f * static_cast<float>(side)), ground},
                       {x + length, std::max(depth, depth + 10.0f * static_cast<float>(side)), ground + 6.0f + 10.0f * u(rng)}});
      x += length + (u(rng) < 0.3f ? 10.0f : 0.5f);
    }
  }
  for (int i = 0; i < 14; ++i) {  // parked cars along both kerbs
    const float x = -60.0f + 120.0f * u(rng), y = (i % 2 ? 1.0f : -1.0f) * (5.5f + 0.5f * u(rng));
    boxes.push_back({{x, y - 0.9f, ground + 0.2f}, {x + 4.3f, y + 0.9f, ground + 1.5f}});
  }
  std::vector<Pole> poles;
  for (int i = 0; i < 40; ++i) {
    poles.push_back({-65.0f + 130.0f * u(rng), (i % 2 ? 1.0f : -1.0f) * (8.0f + 1.5f * u(rng)), 0.12f + 0.1f * u(rng),
                     ground + 3.0f + 5.0f * u(rng)});
  }
  std::vector<Eigen::Vector3f> hits;
  constexpr float deg = 3.14159265f / 180.0f;
  for (int beam = 0; beam < 64; ++beam) {
    const float elevation = (2.0f - 26.8f * static_cast<float>(beam) / 63.0f) * deg;
    for (int step = 0; step < 1800; ++step) {
      const float azimuth = static_cast<float>(step) * 0.2f * deg;
      const Eigen::Vector3f dir(std::cos(elevation) * std::cos(azimuth), std::cos(elevation) * std::sin(azimuth),
                                std::sin(elevation));
      float best = dir.z() < 0.0f ? ground / dir.z() : std::numeric_limits<float>::max();
      for (const Box& b : boxes) {
        const float t = hit_box(dir, b);
        if (t > 0.0f && t < best) best = t;
      }
      for (const Pole& p : poles) {
        const float t = hit_pole(dir, p, ground);
        if (t > 0.0f && t < best) best = t;
      }
      if (best < max_range) hits.push_back(dir * (best + noise(rng)));
    }
  }
  eadreg::Points3f out(3, static_cast<Eigen::Index>(hits.size()));
  for (std::size_t i = 0; i < hits.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = hits[i];
  return out;
}

// KITTI .bin: float32 x y z intensity per point.
eadreg::Points3f kitti_scan(const char* path) {
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) throw eadreg::io_error(std::string("bench_detector: cannot open ") + path);
  const auto bytes = static_cast<std::size_t>(f.tellg());
  std::vector<float> values(bytes / sizeof(float));
  f.seekg(0);
  f.read(reinterpret_cast<char*>(values.data()), static_cast<std::streamsize>(values.size() * sizeof(float)));
  eadreg::Points3f out(3, static_cast<Eigen::Index>(values.size() / 4));
  for (Eigen::Index i = 0; i < out.cols(); ++i) {
    const auto k = static_cast<std::size_t>(4 * i);
    out.col(i) = Eigen::Vector3f(values[k], values[k + 1], values[k + 2]);
  }
  return out;
}

// The dense cloud the detector sees: voxel 0.3 m, then 16384 random points.
const eadreg::Points3f& dense_cloud() {
  static const eadreg::Points3f dense = [] {
    const char* kitti = std::getenv("EADREG_BENCH_KITTI_BIN");
    const eadreg::Points3f scan = kitti ? kitti_scan(kitti) : simulated_scan(7);
    const eadreg::Points3f voxels = eadreg::voxel_downsample(scan, 0.3);
    return eadreg::random_subset(voxels, 16384, 11).points;
  }();
  return dense;
}

const eadreg::KdTree3f& dense_tree() {
  static const eadreg::KdTree3f tree(dense_cloud());
  return tree;
}

const std::vector<eadreg::SuperpointLevel>& levels() {
  static const std::vector<eadreg::SuperpointLevel> l = eadreg::SuperpointDetector<>{}(dense_cloud());
  return l;
}

// FPFH radius per level (docs/detector.md): index 0 = 256, 1 = 512, 2 = 1024.
float env_or(const char* name, float fallback) {
  const char* v = std::getenv(name);
  return v ? std::strtof(v, nullptr) : fallback;
}
const float fpfh_radius[3] = {env_or("EADREG_BENCH_R256", 1.2f), env_or("EADREG_BENCH_R512", 1.2f),
                              env_or("EADREG_BENCH_R1024", 1.2f)};

int level_of(std::int64_t count) { return count == 256 ? 0 : count == 512 ? 1 : 2; }

void BM_WfpsUniform(benchmark::State& state) {
  const auto count = static_cast<std::size_t>(state.range(0));
  for (auto _ : state) benchmark::DoNotOptimize(eadreg::Wfps<>{}(dense_cloud(), count));
}
BENCHMARK(BM_WfpsUniform)->Arg(1024)->Arg(512)->Arg(256)->Unit(benchmark::kMillisecond);

void BM_WfpsGivenSigma(benchmark::State& state) {
  Eigen::VectorXf sigma(dense_cloud().cols());
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> u(0.001f, 1.0f);
  for (Eigen::Index i = 0; i < sigma.size(); ++i) sigma(i) = u(rng);
  const eadreg::Wfps<eadreg::GivenWeights> wfps{{sigma}};
  for (auto _ : state) benchmark::DoNotOptimize(wfps(dense_cloud(), 1024));
}
BENCHMARK(BM_WfpsGivenSigma)->Unit(benchmark::kMillisecond);

void BM_SaliencySigma(benchmark::State& state) {
  const eadreg::GeometricSaliencyWeights saliency{};
  for (auto _ : state) benchmark::DoNotOptimize(saliency.sigma(dense_cloud()));
}
BENCHMARK(BM_SaliencySigma)->Unit(benchmark::kMillisecond);

void BM_SuperpointLevels(benchmark::State& state) {
  const eadreg::SuperpointDetector<> detector{};
  for (auto _ : state) benchmark::DoNotOptimize(detector(dense_cloud()));
}
BENCHMARK(BM_SuperpointLevels)->Unit(benchmark::kMillisecond);

void BM_NormalsAll(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(eadreg::estimate_normals(dense_tree()));
}
BENCHMARK(BM_NormalsAll)->Unit(benchmark::kMillisecond);

void BM_FpfhLevel(benchmark::State& state) {
  const int level = level_of(state.range(0));
  eadreg::FpfhDescriptor fpfh{};
  fpfh.max_neighbours = static_cast<std::size_t>(env_or("EADREG_BENCH_CAP", 0.0f));
  std::size_t neighbours = 0;
  for (auto _ : state) {
    const eadreg::DescriptorSet set = fpfh.compute(dense_cloud(), dense_tree(), levels()[level].points, fpfh_radius[level]);
    benchmark::DoNotOptimize(set.descriptors.data());
  }
  std::vector<std::uint32_t> idx;
  std::vector<float> d2;
  for (Eigen::Index j = 0; j < levels()[level].points.cols(); ++j) {
    neighbours += eadreg::detail::gather_neighbourhood(dense_tree(), levels()[level].points.col(j),
                                                       {fpfh_radius[level], 0}, idx, d2);
  }
  state.counters["radius_m"] = fpfh_radius[level];
  state.counters["mean_neighbours"] =
      static_cast<double>(neighbours) / static_cast<double>(levels()[level].points.cols());
}
BENCHMARK(BM_FpfhLevel)->Arg(256)->Arg(512)->Arg(1024)->Unit(benchmark::kMillisecond);

// All three levels in one call, sharing the dense normals.
void BM_FpfhAllLevels(benchmark::State& state) {
  eadreg::FpfhDescriptor fpfh{};
  fpfh.max_neighbours = static_cast<std::size_t>(env_or("EADREG_BENCH_CAP", 0.0f));
  const std::vector<eadreg::Points3f> points{levels()[0].points, levels()[1].points, levels()[2].points};
  const std::vector<float> radii(fpfh_radius, fpfh_radius + 3);
  for (auto _ : state) benchmark::DoNotOptimize(fpfh.compute_levels(dense_cloud(), dense_tree(), points, radii));
}
BENCHMARK(BM_FpfhAllLevels)->Unit(benchmark::kMillisecond);

void BM_Uncertainty(benchmark::State& state) {
  const eadreg::GeometricUncertainty uncertainty{};
  for (auto _ : state) {
    benchmark::DoNotOptimize(uncertainty.at(dense_tree(), levels()[2].points, {fpfh_radius[2], 0}));
  }
}
BENCHMARK(BM_Uncertainty)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();

// ---- the learned backbone (features/learned_backbone.hpp, docs/detector.md) ----
// Widths w (Arg): local 4 -> w/2 -> w, context (4 + w) -> w -> w, sigma
// 2w -> w -> 1, D = 32; candidates 2048, k = 32 local and 16 context
// neighbours. Random weights: the time does not depend on their values.
eadreg::WeightsFile backbone_weights(int w) {
  std::mt19937 rng(1);
  std::normal_distribution<float> n(0.0f, 0.3f);
  eadreg::WeightsFile f;
  const auto layer = [&](const std::string& name, Eigen::Index out, Eigen::Index in) {
    Eigen::MatrixXf W(out, in);
    for (Eigen::Index i = 0; i < W.size(); ++i) W.data()[i] = n(rng);
    f.add_matrix(name + ".weight", W);
    f.add_vector(name + ".bias", Eigen::VectorXf::Constant(out, 0.01f));
  };
  layer("backbone.local.0", w / 2, 4);
  layer("backbone.local.1", w, w / 2);
  layer("backbone.context.0", w, 4 + w);
  layer("backbone.context.1", w, w);
  layer("backbone.sigma.0", w, 2 * w);
  layer("backbone.sigma.1", 1, w);
  layer("backbone.descriptor", 32, 2 * w);
  f.set_int("backbone_candidates", 2048);
  f.set_int("backbone_local_k", 32);
  f.set_int("backbone_context_k", 16);
  return f;
}

void BM_BackboneGraph(benchmark::State& state) {  // FPS 16384 -> 2048, kNN 32 dense and 16 candidates
  for (auto _ : state) benchmark::DoNotOptimize(eadreg::backbone_graph(dense_cloud(), dense_tree(), 2048, 32, 16));
}
BENCHMARK(BM_BackboneGraph)->Unit(benchmark::kMillisecond);

void BM_BackboneForward(benchmark::State& state) {
  const eadreg::BackboneNet net = eadreg::BackboneNet::from_weights(backbone_weights(static_cast<int>(state.range(0))));
  const eadreg::BackboneGraph g = eadreg::backbone_graph(dense_cloud(), dense_tree(), 2048, 32, 16);
  for (auto _ : state) benchmark::DoNotOptimize(net.forward(dense_cloud(), g));
  state.counters["MMAC"] = net.macs(2048) / 1e6;
}
BENCHMARK(BM_BackboneForward)->Arg(16)->Arg(32)->Arg(64)->Unit(benchmark::kMillisecond);

// The whole policy per cloud as describe_cloud() runs it: graph, network and
// the sigma-weighted FPS of the levels 1024/512/1024 (the tree is the
// pipeline's, built in preprocessing). The shipped learned model when present.
void BM_LearnedDescribe(benchmark::State& state) {
  eadreg::LearnedDescriptor policy;
  const std::string shipped = EADREG_BENCH_MODEL;
  policy.bind(state.range(0) == 0 && std::ifstream(shipped).good() ? eadreg::WeightsFile::load(shipped)
                                                                   : backbone_weights(state.range(0) ? static_cast<int>(state.range(0)) : 32));
  const std::vector<std::size_t> sizes{1024, 512, 1024};
  for (auto _ : state) benchmark::DoNotOptimize(policy.detect_and_describe(dense_cloud(), dense_tree(), sizes));
}
BENCHMARK(BM_LearnedDescribe)->Arg(0)->Arg(16)->Arg(64)->Unit(benchmark::kMillisecond);
