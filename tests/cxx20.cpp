// What the C++20 executable proves beyond its few unit tests
// (tests/CMakeLists.txt says why the others run in C++17 only): every public
// header compiles (eadreg_all_headers.hpp, generated), both default pipeline
// compositions and their odometry compile whole (explicit instantiation),
// and they register.
#include <catch2/catch.hpp>

#include "eadreg_all_headers.hpp"

#include <eadreg/eadreg.hpp>
#include <eadreg/embedded_model.hpp>
#include <eadreg/odometry/odometry.hpp>
#include <eadreg/sim/simulator.hpp>

#include "fixture_model.hpp"
#include "suburban_pair.hpp"

template class eadreg::Pipeline<>;
template class eadreg::Pipeline<eadreg::SuperpointDetector<eadreg::UniformWeights>, eadreg::LearnedDescriptor>;
template class eadreg::Odometry<eadreg::Pipeline<>>;
template class eadreg::Odometry<eadreg::LearnedPipeline>;

TEST_CASE("C++20: the embedded model registers a simulated pair", "[cxx20]") {
  const auto& pair = eadreg_test::suburban_pair();
  const eadreg::RegistrationResult r = eadreg::align(pair.source.xyz, pair.target.xyz, {eadreg::embedded_model()});
  INFO("status " << eadreg::to_string(r.status) << ": " << r.message);
  REQUIRE(r.ok());
  const eadreg::PairMetrics e = eadreg::evaluate_pair(r.T_target_source, pair.T_target_source);
  CHECK(e.rte_m < 0.05);
  CHECK(e.rre_deg < 0.1);
}

TEST_CASE("C++20: FPFH pipeline and odometry with fixture weights", "[cxx20]") {
  const auto model = eadreg::Model::from_weights(eadreg_test::fixture_weights());
  const eadreg::Pipeline<> pipeline(model);
  const auto& pair = eadreg_test::suburban_pair();
  const eadreg::RegistrationResult r = pipeline.register_pair(pair.source.xyz, pair.target.xyz);
  INFO("status " << eadreg::to_string(r.status) << ": " << r.message);
  REQUIRE(r.ok());
  CHECK(eadreg::evaluate_pair(r.T_target_source, pair.T_target_source).rte_m < 0.1);

  eadreg::sim::SimConfig config;
  config.seed = 11;
  eadreg::sim::Simulator sim(config);
  eadreg::Odometry<> odometry(pipeline);
  for (int k = 0; k < 3; ++k) {
    const eadreg::OdometryStep& s = odometry.add(static_cast<std::size_t>(k), sim.scan(k).xyz);
    INFO("frame " << k << ": " << eadreg::to_string(s.result.status) << " " << s.result.message);
    REQUIRE(s.has_pose);
    const eadreg::PairMetrics e = eadreg::evaluate_pair(s.T_world_sensor, sim.T_target_source(k, 0));
    CHECK(e.rte_m < 0.15);
    if (k == 2) CHECK(s.result.path == eadreg::RegistrationPath::prior);
  }
}
