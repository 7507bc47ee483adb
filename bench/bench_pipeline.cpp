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

/// Both scans described as the pipeline describes them (describe_frame and
/// complete_frame: levels, descriptors, the refinement's 8192 target points
/// and their normals), for the stage benchmarks below.
struct Described {
  eadreg::Frame source, target;
  Described() {
    const eadreg::LearnedPipeline pipeline(model(), eadreg::presets::kitti());
    source = pipeline.describe_frame(pair().source.xyz);
    target = pipeline.describe_frame(pair().target.xyz);
    pipeline.complete_frame(source);
    pipeline.complete_frame(target);
  }
};
const Described& described() {
  static const Described d;
  return d;
}

/// Coarse stage (eq. 3-8) on described clouds.
void BM_CoarsePredictor(benchmark::State& state) {
  const eadreg::CloudFeatures& s = described().source.features;
  const eadreg::CloudFeatures& t = described().target.features;
  const std::vector<bool> all(static_cast<std::size_t>(s.levels[0].points.cols()), true);
  const eadreg::CoarsePredictor predictor;
  for (auto _ : state) {
    benchmark::DoNotOptimize(predictor.predict(s.levels[0].ref(), t.levels[0].ref(), all, all, 8, model()->coarse()));
  }
}
BENCHMARK(BM_CoarsePredictor)->Unit(benchmark::kMillisecond);

/// One fine level of Algorithm 1 (the shipped model runs S = 6).
void BM_DdimLoop(benchmark::State& state) {
  const eadreg::CloudFeatures& s = described().source.features;
  const eadreg::CloudFeatures& t = described().target.features;
  const eadreg::KdTree3f tree(t.levels[1].points);
  const eadreg::DdimScheduler scheduler(model()->hyper().training_steps);
  eadreg::FineStepSettings settings;
  settings.sampling_steps = static_cast<int>(state.range(0));
  settings.time_embedding_dim = model()->hyper().time_embedding_dim;
  settings.logit_scale = static_cast<float>(model()->hyper().fine_logit_scale);
  const eadreg::AutoregressiveDdimRefiner refiner;
  for (auto _ : state) {
    std::mt19937_64 rng(1);
    benchmark::DoNotOptimize(refiner.refine_level(s.levels[1].ref(), t.levels[1].ref(), tree, pair().T_target_source,
                                                  model()->fine(), scheduler, settings, rng));
  }
}
BENCHMARK(BM_DdimLoop)->ArgName("S")->Arg(1)->Arg(3)->Arg(6)->Unit(benchmark::kMillisecond);

/// The target normals of the dense refinement (once per target frame) at
/// its 8192 target points: points:1 from the 48 nearest of all 16384,
/// points:0 from pooled 1 m voxel moments (features/voxel_normals.hpp).
void BM_RefinementNormals(benchmark::State& state) {
  const eadreg::CloudFeatures& t = described().target.features;
  const eadreg::DenseStageOptions options = eadreg::presets::kitti().dense;
  const auto cap = static_cast<Eigen::Index>(options.max_target_points);
  for (auto _ : state) {
    if (state.range(0) == 1) {
      benchmark::DoNotOptimize(eadreg::estimate_normals_at(*t.dense_tree, t.refinement_tree().points(), options.normals));
    } else {
      benchmark::DoNotOptimize(eadreg::stride_subset(eadreg::estimate_voxel_normals(t.dense, options.voxel_normals), cap));
    }
  }
}
BENCHMARK(BM_RefinementNormals)->ArgName("points")->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond);

/// Ranking one coarse answer (docs/pipeline.md): the fine superpoints against the dense target.
void BM_AnswerSupport(benchmark::State& state) {
  const eadreg::CloudFeatures& s = described().source.features;
  const eadreg::CloudFeatures& t = described().target.features;
  for (auto _ : state) {
    benchmark::DoNotOptimize(eadreg::answer_support(s.levels.back().points, pair().T_target_source, t.refinement_tree(),
                                                    t.refinement_normals, t.weak_direction,
                                                    eadreg::presets::kitti().coarse.support_gate_m));
  }
}
BENCHMARK(BM_AnswerSupport)->Unit(benchmark::kMillisecond);

/// Refining one answer: point-to-plane ICP of the 16384 source points onto the 8192 targets.
void BM_DenseRefinement(benchmark::State& state) {
  const eadreg::CloudFeatures& s = described().source.features;
  const eadreg::CloudFeatures& t = described().target.features;
  const eadreg::PointToPlaneIcp icp;
  for (auto _ : state) {
    benchmark::DoNotOptimize(icp.refine(s.dense, t.refinement_tree(), t.refinement_normals, pair().T_target_source));
  }
}
BENCHMARK(BM_DenseRefinement)->Unit(benchmark::kMillisecond);

/// The default preset's final checks on the refined answer (solver/dense_verifier.hpp).
void BM_DenseVerifier(benchmark::State& state) {
  const eadreg::CloudFeatures& s = described().source.features;
  const eadreg::CloudFeatures& t = described().target.features;
  const eadreg::PointToPlaneIcpResult icp =
      eadreg::PointToPlaneIcp{}.refine(s.dense, t.refinement_tree(), t.refinement_normals, pair().T_target_source);
  const eadreg::PipelineOptions options = eadreg::presets::kitti();
  eadreg::DenseVerifierOptions check = options.dense.check;
  check.symmetry.max_tilt_deg = options.coarse.upright.max_tilt_deg;  // as the pipeline passes it
  const eadreg::DenseVerifier verifier{check};
  for (auto _ : state) {
    benchmark::DoNotOptimize(verifier.check(icp, *s.dense_tree, t.refinement_tree(), t.refinement_normals, t.weak_direction));
  }
}
BENCHMARK(BM_DenseVerifier)->Unit(benchmark::kMillisecond);

/// One frame of odometry with a motion prior (docs/odometry.md): the new
/// scan described, the previous one's refinement normals (computed once per
/// frame, when it becomes the target), the refinement from the prior and
/// the final check. The prior is the truth moved by 0.2 m and 0.5 deg, a
/// constant-velocity guess's typical error on KITTI or worse.
void BM_OdometryFrame(benchmark::State& state) {
  const eadreg::LearnedPipeline pipeline(model(), eadreg::presets::odometry());
  eadreg::Transform guess = pair().T_target_source;
  guess.topLeftCorner<3, 3>() = Eigen::AngleAxisd(eadreg::detail::degrees_to_radians(0.5), Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                                guess.topLeftCorner<3, 3>();
  guess.topRightCorner<3, 1>() += Eigen::Vector3d(0.2, 0.0, 0.0);
  for (auto _ : state) {
    state.PauseTiming();
    eadreg::Frame target = pipeline.describe_frame(pair().target.xyz);
    state.ResumeTiming();
    eadreg::Frame source = pipeline.describe_frame(pair().source.xyz);
    const eadreg::RegistrationResult r = pipeline.register_frames(source, target, guess);
    if (r.path != eadreg::RegistrationPath::prior) state.SkipWithError("the prior path did not answer");
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_OdometryFrame)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

// As the CLI: freed work buffers stay in the process (core/memory.hpp).
int main(int argc, char** argv) {
  eadreg::retain_freed_memory();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
