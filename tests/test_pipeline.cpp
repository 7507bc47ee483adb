// The composed pipeline with fixture weights (tests/fixture_model.hpp) on
// simulated pairs: the loop converges, ablations run, results are
// deterministic and independent of threads, and bad input is rejected.
#include <catch2/catch.hpp>

#include <thread>
#include <vector>

#include <eadreg/eadreg.hpp>
#include <eadreg/sim/simulator.hpp>

#include "fixture_model.hpp"
#include "suburban_pair.hpp"

namespace {

std::shared_ptr<const eadreg::Model> fixture_model() {
  static const auto model = eadreg::Model::from_weights(eadreg_test::fixture_weights());
  return model;
}

}  // namespace

TEST_CASE("default preset registers a simulated pair with fixture weights", "[pipeline]") {
  const auto& pair = eadreg_test::suburban_pair();
  const eadreg::RegistrationResult r = eadreg::align(pair.source.xyz, pair.target.xyz, {fixture_model()});
  INFO("status " << eadreg::to_string(r.status) << ": " << r.message);
  REQUIRE(r.ok());
  const eadreg::PairMetrics coarse = eadreg::evaluate_pair(r.T_coarse, pair.T_target_source);
  const eadreg::PairMetrics final_error = eadreg::evaluate_pair(r.T_target_source, pair.T_target_source);
  CHECK(coarse.success);
  CHECK(final_error.rte_m < 0.1);
  CHECK(final_error.rre_deg < 0.2);
  CHECK(r.T_fine_steps.size() == 3);  // one fine level, S = 3
  CHECK(r.source_kept + r.source_filtered == 1024);
  CHECK(r.stage_times.size() >= 6);
}

TEST_CASE("paper preset runs Algorithm 1 on both fine levels", "[pipeline]") {
  const auto& pair = eadreg_test::suburban_pair();
  eadreg::PipelineOptions options = eadreg::presets::paper();
  options.fine.sampling_steps = 2;
  const eadreg::Pipeline<> pipeline(fixture_model(), options);
  const eadreg::RegistrationResult r = pipeline.register_pair(pair.source.xyz, pair.target.xyz);
  INFO("status " << eadreg::to_string(r.status) << ": " << r.message);
  CHECK(r.T_target_source.allFinite());
  if (r.status != eadreg::Status::degenerate) CHECK(r.T_fine_steps.size() == 4);  // 2 levels x S = 2
  CHECK(r.source_kept + r.source_filtered == 256);
  CHECK(r.source_ground == 0);  // not in the paper
}

TEST_CASE("ablations: only coarse and without GMM", "[pipeline]") {
  const auto& pair = eadreg_test::suburban_pair();
  eadreg::PipelineOptions options = eadreg::presets::kitti();
  options.fine.enabled = false;
  options.gmm.enabled = false;
  options.dense.enabled = false;
  const eadreg::Pipeline<> pipeline(fixture_model(), options);
  const eadreg::RegistrationResult r = pipeline.register_pair(pair.source.xyz, pair.target.xyz);
  CHECK(r.T_fine_steps.empty());
  // Without GMM only the ground mask removes superpoints.
  CHECK(r.source_ground > 100);
  CHECK(r.source_filtered == r.source_ground);
  CHECK(r.target_filtered == r.target_ground);
  CHECK(r.T_target_source.isApprox(r.T_coarse));
}

TEST_CASE("results are deterministic and the same with two threads", "[pipeline]") {
  const auto& pair = eadreg_test::suburban_pair();
  eadreg::PipelineOptions options = eadreg::presets::kitti();
  options.seed = 3;
  const eadreg::Pipeline<> serial(fixture_model(), options);
  const eadreg::RegistrationResult a = serial.register_pair(pair.source.xyz, pair.target.xyz);
  const eadreg::RegistrationResult b = serial.register_pair(pair.source.xyz, pair.target.xyz);
  CHECK(a.T_target_source == b.T_target_source);
  options.threads = 2;
  const eadreg::Pipeline<> parallel(fixture_model(), options);
  CHECK(parallel.register_pair(pair.source.xyz, pair.target.xyz).T_target_source == a.T_target_source);
  // One loaded model shared by concurrent registrations.
  eadreg::RegistrationResult concurrent[2];
  std::thread worker([&] { concurrent[0] = serial.register_pair(pair.source.xyz, pair.target.xyz); });
  concurrent[1] = serial.register_pair(pair.source.xyz, pair.target.xyz);
  worker.join();
  CHECK(concurrent[0].T_target_source == a.T_target_source);
  CHECK(concurrent[1].T_target_source == a.T_target_source);
}

TEST_CASE("retain_freed_memory takes effect with glibc and changes no answer", "[pipeline]") {
  const auto& pair = eadreg_test::suburban_pair();
  const eadreg::Pipeline<> pipeline(fixture_model(), eadreg::presets::kitti());
  const eadreg::RegistrationResult before = pipeline.register_pair(pair.source.xyz, pair.target.xyz);
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  eadreg::retain_freed_memory();  // the sanitizers' allocators ignore mallopt
#elif defined(__GLIBC__)
  CHECK(eadreg::retain_freed_memory());
#else
  CHECK_FALSE(eadreg::retain_freed_memory());
#endif
  const eadreg::RegistrationResult after = pipeline.register_pair(pair.source.xyz, pair.target.xyz);
  CHECK(after.T_target_source == before.T_target_source);
  CHECK(after.status == before.status);
}

TEST_CASE("pipeline input checks", "[pipeline]") {
  const auto& pair = eadreg_test::suburban_pair();
  const eadreg::Points3f empty(3, 0);
  CHECK_THROWS_AS(eadreg::align(empty, pair.target.xyz, {fixture_model()}), eadreg::invalid_argument);
  eadreg::Points3f with_nan = pair.source.xyz;
  with_nan(1, 7) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(eadreg::align(with_nan, pair.target.xyz, {fixture_model()}), Catch::Contains("NaN"));
  CHECK_THROWS_AS(eadreg::align(pair.source.xyz, pair.target.xyz, {nullptr}), eadreg::invalid_argument);
  const eadreg::Points3f tiny = pair.source.xyz.leftCols(5);
  CHECK(eadreg::align(tiny, pair.target.xyz, {fixture_model()}).status == eadreg::Status::too_few_points);
  eadreg::PipelineOptions bad = eadreg::presets::kitti();
  bad.threads = 0;
  CHECK_THROWS_AS(eadreg::align(pair.source.xyz, pair.target.xyz, {fixture_model(), bad}), eadreg::invalid_argument);
  // Each invalid option is rejected with its name in the message.
  const auto rejected = [&pair](void (*spoil)(eadreg::PipelineOptions&), const char* name) {
    eadreg::PipelineOptions options = eadreg::presets::kitti();
    spoil(options);
    CHECK_THROWS_WITH(eadreg::align(pair.source.xyz, pair.target.xyz, {fixture_model(), options}), Catch::Contains(name));
  };
  rejected([](eadreg::PipelineOptions& o) { o.coarse.hypotheses = 0; }, "coarse.hypotheses");
  rejected([](eadreg::PipelineOptions& o) { o.coarse.cliques = 0; }, "coarse.cliques");
  rejected([](eadreg::PipelineOptions& o) { o.coarse.support_gate_m = 0.0; }, "coarse.support_gate_m");
  rejected([](eadreg::PipelineOptions& o) { o.coarse.retry_k = -1; }, "coarse.retry_k");
  rejected([](eadreg::PipelineOptions& o) { o.coarse.upright.max_tilt_deg = 181.0; }, "coarse.upright.max_tilt_deg");
  rejected([](eadreg::PipelineOptions& o) { o.dense.check.support_gate_m = 0.0; }, "support_gate_m");
  rejected([](eadreg::PipelineOptions& o) { o.dense.local_minimum_restarts = -1; }, "dense.local_minimum_restarts");
  rejected([](eadreg::PipelineOptions& o) { o.fine.final_solve.iterations = -1; }, "fine.final_solve");
  rejected([](eadreg::PipelineOptions& o) { o.fine.final_solve.scale = 0.0; }, "fine.final_solve");
  rejected([](eadreg::PipelineOptions& o) { o.fine.final_solve.scale = std::numeric_limits<double>::infinity(); }, "fine.final_solve");
  // A model trained on other descriptors cannot drive this pipeline.
  CHECK_THROWS_WITH(eadreg::Pipeline<>(eadreg::Model::from_weights(eadreg_test::fixture_weights(16))),
                    Catch::Contains("16-d"));
}

TEST_CASE("user point types go through align()", "[pipeline]") {
  struct XYZ {
    float x, y, z;
  };
  const auto& pair = eadreg_test::suburban_pair();
  std::vector<XYZ> source, target;
  for (Eigen::Index i = 0; i < pair.source.xyz.cols(); ++i) source.push_back({pair.source.xyz(0, i), pair.source.xyz(1, i), pair.source.xyz(2, i)});
  for (Eigen::Index i = 0; i < pair.target.xyz.cols(); ++i) target.push_back({pair.target.xyz(0, i), pair.target.xyz(1, i), pair.target.xyz(2, i)});
  const eadreg::RegistrationResult from_structs = eadreg::align(source, target, {fixture_model()});
  const eadreg::RegistrationResult from_matrix = eadreg::align(pair.source.xyz, pair.target.xyz, {fixture_model()});
  CHECK(from_structs.T_target_source == from_matrix.T_target_source);
}

namespace {
struct NoStageCalls {
  std::vector<std::size_t> sizes;
};
}  // namespace

TEST_CASE("each policy slot's required call is detected", "[pipeline]") {
  using eadreg::detail::policy_has;
  namespace d = eadreg::detail;
  STATIC_REQUIRE(policy_has<eadreg::Preprocessor, d::sampler_call>::value);
  STATIC_REQUIRE(policy_has<eadreg::SuperpointDetector<>, d::detector_call>::value);
  STATIC_REQUIRE(policy_has<eadreg::FpfhDescriptor, d::descriptor_identity>::value);
  STATIC_REQUIRE(policy_has<eadreg::FpfhDescriptor, d::descriptor_compute>::value);
  STATIC_REQUIRE(policy_has<eadreg::LearnedDescriptor, d::descriptor_identity>::value);
  STATIC_REQUIRE(d::has_detect_and_describe<eadreg::LearnedDescriptor>::value);
  STATIC_REQUIRE(policy_has<eadreg::BgmmFilter<eadreg::MeanDistance>, d::outlier_filter_call>::value);
  STATIC_REQUIRE(policy_has<eadreg::NullOutlierFilter, d::outlier_filter_call>::value);
  STATIC_REQUIRE(policy_has<eadreg::CoarsePredictor, d::predictor_call>::value);
  STATIC_REQUIRE(policy_has<eadreg::SpectralConsistency, d::consistency_call>::value);
  STATIC_REQUIRE(policy_has<eadreg::AutoregressiveDdimRefiner, d::refiner_call>::value);
  STATIC_REQUIRE(policy_has<eadreg::PointToPlaneIcp, d::dense_refiner_call>::value);
  // A type without the calls fails every requirement but the sizes.
  STATIC_REQUIRE(policy_has<NoStageCalls, d::detector_sizes>::value);
  STATIC_REQUIRE_FALSE(policy_has<NoStageCalls, d::sampler_call>::value);
  STATIC_REQUIRE_FALSE(policy_has<NoStageCalls, d::detector_call>::value);
  STATIC_REQUIRE_FALSE(policy_has<NoStageCalls, d::descriptor_compute>::value);
  STATIC_REQUIRE_FALSE(policy_has<NoStageCalls, d::descriptor_identity>::value);
  STATIC_REQUIRE_FALSE(policy_has<NoStageCalls, d::outlier_filter_call>::value);
  STATIC_REQUIRE_FALSE(policy_has<NoStageCalls, d::predictor_call>::value);
  STATIC_REQUIRE_FALSE(policy_has<NoStageCalls, d::consistency_call>::value);
  STATIC_REQUIRE_FALSE(policy_has<NoStageCalls, d::refiner_call>::value);
  STATIC_REQUIRE_FALSE(policy_has<NoStageCalls, d::dense_refiner_call>::value);
}
