// The whole pipeline and its stages on a simulated HDL-64E pair (~120k raw
// points per scan, 16384 after preprocessing), with the shipped model (the
// learned backbone); BM_Pipeline also with the FPFH baseline model.
#include <benchmark/benchmark.h>

#include <random>

#include <eadreg/eadreg.hpp>
#include <eadreg/sim/simulator.hpp>

namespace {

const eadreg::sim::ScanPair& pair() {
  static const eadreg::sim::ScanPair p = [] {
    eadreg::sim::SimConfig config;
    config.seed = 5;
    return eadreg::sim::make_pair(config, 0, 10);
  }();
  return p;
}

std::shared_ptr<const eadreg::Model> model() {
  static const auto m = eadreg::Model::load(EADREG_BENCH_MODEL);
  return m;
}

std::shared_ptr<const eadreg::Model> fpfh_model() {
  static const auto m = eadreg::Model::load(EADREG_BENCH_FPFH_MODEL);
  return m;
}

eadreg::PipelineOptions preset(int which) { return which == 0 ? eadreg::presets::kitti() : eadreg::presets::paper(); }

void BM_Pipeline(benchmark::State& state) {
  eadreg::PipelineOptions options = preset(static_cast<int>(state.range(0)));
  options.threads = static_cast<int>(state.range(1));
  const eadreg::ModelPipeline pipeline(state.range(2) ? fpfh_model() : model(), options);
  for (auto _ : state) benchmark::DoNotOptimize(pipeline.register_pair(pair().source.xyz, pair().target.xyz));
}
BENCHMARK(BM_Pipeline)
    ->ArgNames({"paper", "threads", "fpfh"})
    ->Args({0, 1, 0})
    ->Args({0, 2, 0})
    ->Args({1, 1, 0})
    ->Args({0, 1, 1})
    ->Args({1, 1, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

/// The default preset at N dense points per cloud, from one finer voxel grid
/// (0.05 m) so that only the point count changes: the cost should grow no
/// faster than N.
void BM_PipelineScale(benchmark::State& state) {
  const auto points = static_cast<std::size_t>(state.range(0));
  eadreg::LearnedPipeline pipeline(model(), eadreg::presets::kitti());
  pipeline.sampler = eadreg::Preprocessor{eadreg::VoxelGridParams{0.05}, points};
  if (static_cast<std::size_t>(pipeline.sampler(pair().target.xyz.cast<float>(), 0).voxels) < points) {
    state.SkipWithError("fewer voxels than points at 0.05 m");
    return;
  }
  for (auto _ : state) benchmark::DoNotOptimize(pipeline.register_pair(pair().source.xyz, pair().target.xyz));
}
BENCHMARK(BM_PipelineScale)->ArgName("points")->Arg(4096)->Arg(16384)->Arg(65536)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Preprocess(benchmark::State& state) {
  const eadreg::Preprocessor sampler;
  for (auto _ : state) benchmark::DoNotOptimize(sampler(pair().source.xyz, 1));
}
BENCHMARK(BM_Preprocess)->Unit(benchmark::kMillisecond);

void BM_Describe(benchmark::State& state) {
  const eadreg::LearnedPipeline pipeline(model(), eadreg::presets::kitti());
  for (auto _ : state) benchmark::DoNotOptimize(pipeline.describe(pair().source.xyz, 1));
}
BENCHMARK(BM_Describe)->Unit(benchmark::kMillisecond);

/// Coarse stage (eq. 3-8) and one fine level of Algorithm 1 (S = 3) on
/// described clouds.
struct Described {
  eadreg::CloudFeatures source, target;
  Described() {
    const eadreg::LearnedPipeline pipeline(model(), eadreg::presets::kitti());
    source = pipeline.describe(pair().source.xyz, 1);
    target = pipeline.describe(pair().target.xyz, 2);
  }
};
const Described& described() {
  static const Described d;
  return d;
}

void BM_CoarsePredictor(benchmark::State& state) {
  const auto& d = described();
  const std::vector<bool> all(static_cast<std::size_t>(d.source.levels[0].points.cols()), true);
  const eadreg::CoarsePredictor predictor;
  for (auto _ : state) {
    benchmark::DoNotOptimize(predictor.predict(d.source.levels[0].ref(), d.target.levels[0].ref(), all, all, 8, model()->coarse()));
  }
}
BENCHMARK(BM_CoarsePredictor)->Unit(benchmark::kMillisecond);

void BM_DdimLoop(benchmark::State& state) {
  const auto& d = described();
  const eadreg::KdTree3f tree(d.target.levels[1].points);
  const eadreg::DdimScheduler scheduler(model()->hyper().training_steps);
  eadreg::FineStepSettings settings;
  settings.sampling_steps = static_cast<int>(state.range(0));
  settings.time_embedding_dim = model()->hyper().time_embedding_dim;
  settings.logit_scale = static_cast<float>(model()->hyper().fine_logit_scale);
  const eadreg::AutoregressiveDdimRefiner refiner;
  for (auto _ : state) {
    std::mt19937_64 rng(1);
    benchmark::DoNotOptimize(refiner.refine_level(d.source.levels[1].ref(), d.target.levels[1].ref(), tree, pair().T_target_source,
                                                  model()->fine(), scheduler, settings, rng));
  }
}
BENCHMARK(BM_DdimLoop)->ArgName("S")->Arg(1)->Arg(3)->Unit(benchmark::kMillisecond);

/// The target normals of the dense refinement, computed once per pair.
const eadreg::Points3f& refinement_normals() {
  static const eadreg::Points3f n =
      eadreg::estimate_normals(*described().target.dense_tree, eadreg::presets::kitti().dense.normals);
  return n;
}

void BM_RefinementNormals(benchmark::State& state) {
  const auto& d = described();
  const eadreg::NormalOptions options = eadreg::presets::kitti().dense.normals;
  for (auto _ : state) benchmark::DoNotOptimize(eadreg::estimate_normals(*d.target.dense_tree, options));
}
BENCHMARK(BM_RefinementNormals)->Unit(benchmark::kMillisecond);

/// Ranking one coarse answer (docs/pipeline.md): the fine superpoints against the dense target.
void BM_AnswerSupport(benchmark::State& state) {
  const auto& d = described();
  const Eigen::Vector2d weak = eadreg::least_constrained_direction(refinement_normals());
  for (auto _ : state) {
    benchmark::DoNotOptimize(eadreg::answer_support(d.source.levels.back().points, pair().T_target_source,
                                                    *d.target.dense_tree, refinement_normals(), weak,
                                                    eadreg::presets::kitti().coarse.support_gate_m));
  }
}
BENCHMARK(BM_AnswerSupport)->Unit(benchmark::kMillisecond);

/// Refining one answer: point-to-plane ICP on the 16384 points.
void BM_DenseRefinement(benchmark::State& state) {
  const auto& d = described();
  const eadreg::Points3f& normals = refinement_normals();
  const eadreg::PointToPlaneIcp icp;
  for (auto _ : state) {
    benchmark::DoNotOptimize(icp.refine(d.source.dense, *d.target.dense_tree, normals, pair().T_target_source));
  }
}
BENCHMARK(BM_DenseRefinement)->Unit(benchmark::kMillisecond);

/// The default preset's final checks on the refined answer (solver/dense_verifier.hpp).
void BM_DenseVerifier(benchmark::State& state) {
  const auto& d = described();
  const eadreg::Points3f& normals = refinement_normals();
  const Eigen::Vector2d weak = eadreg::least_constrained_direction(normals);
  const eadreg::PointToPlaneIcpResult icp =
      eadreg::PointToPlaneIcp{}.refine(d.source.dense, *d.target.dense_tree, normals, pair().T_target_source);
  const eadreg::DenseVerifier verifier{eadreg::presets::kitti().dense.check};
  for (auto _ : state) benchmark::DoNotOptimize(verifier.check(icp, d.source.dense, *d.target.dense_tree, normals, weak));
}
BENCHMARK(BM_DenseVerifier)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
