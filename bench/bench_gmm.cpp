// Coarse- and fine-stage geometry without networks: GMM EM (eq. 1) on the
// 256 coarse and 1024 fine superpoints (J = 8), the BGMM filter (eq. 2),
// top-K candidates (descriptor K=8 at 256x256 with D=33; 3D K=3 at 1024)
// and the feature tensors (eq. 3-5 and 11-12). Inputs: two LiDAR-like scans
// of one street, 10 m apart, each reduced to 16384 points, then plain FPS.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <benchmark/benchmark.h>

#include <eadreg/correspondence/candidates.hpp>
#include <eadreg/correspondence/features.hpp>
#include <eadreg/gmm/bgmm_filter.hpp>
#include <eadreg/gmm/em_fitter.hpp>
#include <eadreg/sampling/wfps.hpp>

namespace {

using namespace eadreg;

// --------------------------------------------------------------- scans ----
// A 64-beam spinning LiDAR 1.73 m above the road of a street canyon: ground,
// facades at y = ±14 m with a gap (cross street), an end wall, parked cars
// and poles as boxes. Hits beyond 80 m are dropped, so density falls with
// range as in a real scan.
struct Box {
  Eigen::Vector3f lo, hi;
};

// Entry distance of a ray into a box (slab method), or a negative value.
float ray_box(const Eigen::Vector3f& o, const Eigen::Vector3f& d, const Box& b) {
  float t0 = 0.0f, t1 = 1e9f;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d(a)) < 1e-9f) {
      if (o(a) < b.lo(a) || o(a) > b.hi(a)) return -1.0f;
      continue;
    }
    float ta = (b.lo(a) - o(a)) / d(a), tb = (b.hi(a) - o(a)) / d(a);
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return -1.0f;
  }
  return t0 > 1e-3f ? t0 : -1.0f;
}

std::vector<Box> street() {
  std::vector<Box> boxes = {
      {{-200, -200, -0.05f}, {200, 200, 0.0f}},  // road and pavements
      {{-200, 14, 0}, {20, 16, 15}},            // left facade, up to the cross street
      {{32, 14, 0}, {200, 16, 18}},             // left facade after it
      {{-200, -16, 0}, {200, -14, 12}},         // right facade
      {{70, -16, 0}, {72, 16, 20}},             // end wall
  };
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (int i = 0; i < 24; ++i) {  // parked cars on both sides
    const float x = -60.0f + 5.5f * static_cast<float>(i), side = (i % 2 ? 1.0f : -1.0f);
    if (u(rng) < 0.3f) continue;
    const float y = side * (10.5f + u(rng));
    boxes.push_back({{x, y - 0.9f, 0}, {x + 4.2f, y + 0.9f, 1.5f}});
  }
  for (int i = 0; i < 16; ++i) {  // poles
    const float x = -70.0f + 9.0f * static_cast<float>(i), y = (i % 2 ? 12.5f : -12.5f);
    boxes.push_back({{x, y, 0}, {x + 0.25f, y + 0.25f, 6.0f}});
  }
  return boxes;
}

// One scan from a sensor at (x, y, 1.73) with yaw, in the sensor frame,
// randomly reduced to n points.
Points3f scan(const std::vector<Box>& boxes, float x, float y, float yaw, Eigen::Index n, std::uint64_t seed) {
  const Eigen::Vector3f origin(x, y, 1.73f);
  const Eigen::Matrix3f R = Eigen::AngleAxisf(yaw, Eigen::Vector3f::UnitZ()).toRotationMatrix();
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> noise(0.0f, 0.02f);
  std::vector<Eigen::Vector3f> hits;
  for (int ring = 0; ring < 64; ++ring) {
    const float elevation = (-24.8f + 26.8f * static_cast<float>(ring) / 63.0f) * 3.14159265f / 180.0f;
    for (int step = 0; step < 1024; ++step) {
      const float azimuth = 2.0f * 3.14159265f * static_cast<float>(step) / 1024.0f;
      const Eigen::Vector3f d_sensor(std::cos(elevation) * std::cos(azimuth), std::cos(elevation) * std::sin(azimuth),
                                     std::sin(elevation));
      const Eigen::Vector3f d = R * d_sensor;
      float best = 80.0f;
      for (const Box& b : boxes) {
        const float t = ray_box(origin, d, b);
        if (t > 0.0f && t < best) best = t;
      }
      if (best < 80.0f) hits.push_back(d_sensor * (best + noise(rng)));
    }
  }
  std::shuffle(hits.begin(), hits.end(), rng);
  Points3f out(3, n);
  for (Eigen::Index i = 0; i < n; ++i) out.col(i) = hits[static_cast<std::size_t>(i) % hits.size()];
  return out;
}

// FPFH-like descriptors: three 11-bin histograms, each summing to 100.
Descriptors fpfh_like(Eigen::Index n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::gamma_distribution<float> g(0.7f, 1.0f);
  Descriptors d(33, n);
  for (Eigen::Index j = 0; j < n; ++j)
    for (int h = 0; h < 3; ++h) {
      float sum = 0.0f;
      for (int b = 0; b < 11; ++b) sum += (d(h * 11 + b, j) = g(rng) + 1e-3f);
      d.block(h * 11, j, 11, 1) *= 100.0f / sum;
    }
  return d;
}

struct Level {
  Points3f points;
  Descriptors descriptors;
  Eigen::VectorXf uncertainties;
};

Level superpoints(const Points3f& dense, Eigen::Index count, std::uint64_t seed) {
  const auto ids = weighted_farthest_point_sampling(dense, nullptr, static_cast<std::size_t>(count));
  Level l;
  l.points.resize(3, count);
  for (Eigen::Index i = 0; i < count; ++i) l.points.col(i) = dense.col(ids[static_cast<std::size_t>(i)]);
  l.descriptors = fpfh_like(count, seed);
  std::mt19937_64 rng(seed + 1);
  std::uniform_real_distribution<float> u(0.01f, 1.0f);
  l.uncertainties.resize(count);
  for (Eigen::Index i = 0; i < count; ++i) l.uncertainties(i) = u(rng);
  return l;
}

struct Pair {
  Level source_coarse, target_coarse, source_fine, target_fine;
};

const Pair& pair() {
  static const Pair p = [] {
    const auto boxes = street();
    const Points3f source = scan(boxes, 0.0f, 0.0f, 0.0f, 16384, 1);
    const Points3f target = scan(boxes, 10.0f, 0.3f, 0.03f, 16384, 2);  // KITTI-like 10 m step
    return Pair{superpoints(source, 256, 11), superpoints(target, 256, 12), superpoints(source, 1024, 13),
                superpoints(target, 1024, 14)};
  }();
  return p;
}

// -------------------------------------------------------------- benches ---
void BM_GmmEm(benchmark::State& state) {
  const Level& l = state.range(0) == 256 ? pair().source_coarse : pair().source_fine;
  GmmEmFitter fitter;  // J = 8, FPS seeds, tol 1e-3
  int iterations = 0;
  for (auto _ : state) {
    GmmFit fit = fitter.fit(l.points);
    iterations = fit.mixture.iterations;
    benchmark::DoNotOptimize(fit);
  }
  state.counters["em_iterations"] = iterations;
}
BENCHMARK(BM_GmmEm)->Arg(256)->Arg(1024)->Unit(benchmark::kMicrosecond);

void BM_GmmEmFixed30Iterations(benchmark::State& state) {
  GmmOptions o;
  o.tol = 0.0;
  o.max_iter = 30;
  const GmmEmFitter fitter(o);
  for (auto _ : state) benchmark::DoNotOptimize(fitter.fit(pair().source_coarse.points));
}
BENCHMARK(BM_GmmEmFixed30Iterations)->Unit(benchmark::kMicrosecond);

template <typename Distance>
void BM_BgmmFilter(benchmark::State& state) {
  BgmmFilter<Distance> f;
  std::int64_t kept = 0;
  for (auto _ : state) {
    OutlierFilterResult r = f.filter(pair().source_coarse.points, pair().target_coarse.points);
    kept = r.kept_source_points();
    benchmark::DoNotOptimize(r);
  }
  state.counters["kept_source_points"] = static_cast<double>(kept);
}
BENCHMARK_TEMPLATE(BM_BgmmFilter, MeanDistance)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_BgmmFilter, BhattacharyyaDistance)->Unit(benchmark::kMicrosecond);

void BM_BgmmSelectOnly(benchmark::State& state) {
  BgmmFilter<> f;
  const GmmFit s = f.fitter.fit(pair().source_coarse.points), t = f.fitter.fit(pair().target_coarse.points);
  for (auto _ : state) benchmark::DoNotOptimize(f.filter_fits(s, t));
}
BENCHMARK(BM_BgmmSelectOnly)->Unit(benchmark::kMicrosecond);

const OutlierFilterResult& coarse_masks() {
  static const OutlierFilterResult r = BgmmFilter<>{}.filter(pair().source_coarse.points, pair().target_coarse.points);
  return r;
}

void BM_DescriptorCandidates(benchmark::State& state) {
  const auto& p = pair();
  const auto& m = coarse_masks();
  for (auto _ : state)
    benchmark::DoNotOptimize(
        descriptor_candidates(p.source_coarse.descriptors, p.target_coarse.descriptors, 8, m.source_mask, m.target_mask));
  state.counters["kept_sources"] = static_cast<double>(m.kept_source_points());
}
BENCHMARK(BM_DescriptorCandidates)->Unit(benchmark::kMicrosecond);

void BM_DescriptorCandidatesAllKept(benchmark::State& state) {
  const auto& p = pair();
  for (auto _ : state)
    benchmark::DoNotOptimize(descriptor_candidates(p.source_coarse.descriptors, p.target_coarse.descriptors, 8));
}
BENCHMARK(BM_DescriptorCandidatesAllKept)->Unit(benchmark::kMicrosecond);

void BM_SpatialCandidates(benchmark::State& state) {
  const auto& p = pair();
  const KdTree3f tree(p.target_fine.points);
  for (auto _ : state) benchmark::DoNotOptimize(spatial_candidates(p.source_fine.points, tree, 3));
}
BENCHMARK(BM_SpatialCandidates)->Unit(benchmark::kMicrosecond);

void BM_SpatialCandidatesWithTreeBuild(benchmark::State& state) {
  const auto& p = pair();
  for (auto _ : state) benchmark::DoNotOptimize(spatial_candidates(p.source_fine.points, p.target_fine.points, 3));
}
BENCHMARK(BM_SpatialCandidatesWithTreeBuild)->Unit(benchmark::kMicrosecond);

void BM_CoarseFeatures(benchmark::State& state) {
  const auto& p = pair();
  const auto& m = coarse_masks();
  const Candidates c =
      descriptor_candidates(p.source_coarse.descriptors, p.target_coarse.descriptors, 8, m.source_mask, m.target_mask);
  const SuperpointsRef s{p.source_coarse.points, p.source_coarse.descriptors, p.source_coarse.uncertainties};
  const SuperpointsRef t{p.target_coarse.points, p.target_coarse.descriptors, p.target_coarse.uncertainties};
  for (auto _ : state) benchmark::DoNotOptimize(coarse_features(s, t, c));
  state.counters["columns"] = static_cast<double>(c.size() * c.k());
}
BENCHMARK(BM_CoarseFeatures)->Unit(benchmark::kMicrosecond);

void BM_FineFeatures(benchmark::State& state) {
  const auto& p = pair();
  const Candidates c = spatial_candidates(p.source_fine.points, p.target_fine.points, 3);
  const SuperpointsRef s{p.source_fine.points, p.source_fine.descriptors, p.source_fine.uncertainties};
  const SuperpointsRef t{p.target_fine.points, p.target_fine.descriptors, p.target_fine.uncertainties};
  for (auto _ : state) benchmark::DoNotOptimize(fine_features(s, t, c));
}
BENCHMARK(BM_FineFeatures)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
