// AutoregressiveDdimRefiner (Algorithm 1) with the shipped model on a
// simulated pair whose answer is known: from a perturbed ground truth the
// fine stage must move towards the truth, and what it is shown as C_t must
// change its answer (the diffusion state is an input it uses).
#include <catch2/catch.hpp>

#include <random>
#include <string>

#include <eadreg/eadreg.hpp>
#include <eadreg/sim/simulator.hpp>

namespace {

struct FineScene {
  std::shared_ptr<const eadreg::Model> model;
  eadreg::CloudFeatures source, target;
  eadreg::Transform T_truth;
};

const FineScene& fine_scene() {
  static const FineScene scene = [] {
    eadreg::sim::SimConfig config;
    config.seed = 23;
    config.style = eadreg::sim::SceneStyle::suburban;
    const eadreg::sim::ScanPair pair = eadreg::sim::make_pair(config, 5, 10);
    FineScene s;
    // The FPFH baseline model: Pipeline<> computes FPFH descriptors.
    s.model = eadreg::Model::load(std::string(EADREG_SOURCE_DIR) + "/models/eadreg-fpfh.eadw");
    const eadreg::Pipeline<> pipeline(s.model, eadreg::presets::paper());
    s.source = pipeline.describe(pair.source.xyz.cast<float>(), 0);
    s.target = pipeline.describe(pair.target.xyz.cast<float>(), 0);
    s.T_truth = pair.T_target_source;
    return s;
  }();
  return scene;
}

/// The truth moved by 0.8 m and 1.5 degrees of yaw.
eadreg::Transform perturbed(const eadreg::Transform& T) {
  eadreg::Transform D = eadreg::Transform::Identity();
  D.block<3, 3>(0, 0) = Eigen::AngleAxisd(1.5 * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  D.block<3, 1>(0, 3) = Eigen::Vector3d(0.6, -0.5, 0.1);
  return D * T;
}

eadreg::DdimScheduler model_scheduler(const FineScene& s) {
  const auto& h = s.model->hyper();
  return eadreg::DdimScheduler(h.training_steps, eadreg::noise_schedule_from_string(h.noise_schedule));
}

/// The fine step settings the model was trained with.
eadreg::FineStepSettings model_settings(const FineScene& s) {
  const auto& h = s.model->hyper();
  eadreg::FineStepSettings settings;
  settings.K = h.fine_k;
  settings.sampling_steps = h.sampling_steps;
  settings.time_embedding_dim = h.time_embedding_dim;
  settings.logit_scale = static_cast<float>(h.fine_logit_scale);
  return settings;
}

eadreg::Transform run_fine_levels(const FineScene& s, const eadreg::Transform& start, eadreg::FineState state) {
  const auto& h = s.model->hyper();
  const eadreg::DdimScheduler scheduler = model_scheduler(s);
  eadreg::FineStepSettings settings = model_settings(s);
  settings.state = state;
  std::mt19937_64 rng(5);
  eadreg::Transform T = start;
  for (std::size_t l = 1; l < s.source.levels.size(); ++l) {
    const eadreg::KdTree3f tree(s.target.levels[l].points);
    const eadreg::FineLevelResult level = eadreg::AutoregressiveDdimRefiner{}.refine_level(
        s.source.levels[l].ref(), s.target.levels[l].ref(), tree, T, s.model->fine(), scheduler, settings, rng);
    REQUIRE(!level.degenerate);
    REQUIRE(level.step_transforms.size() == static_cast<std::size_t>(h.sampling_steps));
    T = level.T_target_source;
  }
  return T;
}

}  // namespace

TEST_CASE("fine stage: Algorithm 1 moves a perturbed answer towards the truth", "[fine]") {
  const FineScene& s = fine_scene();
  REQUIRE(s.source.levels.size() >= 2);
  const eadreg::Transform start = perturbed(s.T_truth);
  const eadreg::PairMetrics before = eadreg::evaluate_pair(start, s.T_truth);
  const eadreg::PairMetrics after = eadreg::evaluate_pair(run_fine_levels(s, start, eadreg::FineState::denoised), s.T_truth);
  INFO("RTE " << before.rte_m << " -> " << after.rte_m << " m, RRE " << before.rre_deg << " -> " << after.rre_deg << " deg");
  CHECK(after.rte_m < 0.5 * before.rte_m);
  CHECK(after.rre_deg < 0.5 * before.rre_deg);
}

TEST_CASE("fine stage: the diffusion state C_t is an input that changes the answer", "[fine]") {
  const FineScene& s = fine_scene();
  const eadreg::Transform start = perturbed(s.T_truth);
  const eadreg::Transform real = run_fine_levels(s, start, eadreg::FineState::denoised);
  const eadreg::Transform zero = run_fine_levels(s, start, eadreg::FineState::zero);
  const eadreg::Transform noise = run_fine_levels(s, start, eadreg::FineState::fresh_noise);
  CHECK((real - zero).cwiseAbs().maxCoeff() > 1e-4);
  CHECK((real - noise).cwiseAbs().maxCoeff() > 1e-4);
  CHECK_THROWS_AS(eadreg::fine_state_from_string("blind"), eadreg::invalid_argument);
}

TEST_CASE("fine stage: refine_level_from rejects a C_T of the wrong shape", "[fine]") {
  const FineScene& s = fine_scene();
  const auto& h = s.model->hyper();
  const eadreg::DdimScheduler scheduler = model_scheduler(s);
  const eadreg::FineStepSettings settings = model_settings(s);
  std::mt19937_64 rng(0);
  const eadreg::KdTree3f tree(s.target.levels[1].points);
  const Eigen::MatrixXf wrong = Eigen::MatrixXf::Zero(h.fine_k + 1, s.source.levels[1].points.cols());
  CHECK_THROWS_AS(eadreg::AutoregressiveDdimRefiner{}.refine_level_from(s.source.levels[1].ref(), s.target.levels[1].ref(), tree,
                                                                          s.T_truth, wrong, s.model->fine(), scheduler, settings, rng),
                  eadreg::invalid_argument);
}

TEST_CASE("fine stage: the re-weighted solve acts on a level's last step only", "[fine]") {
  const FineScene& s = fine_scene();
  const eadreg::DdimScheduler scheduler = model_scheduler(s);
  eadreg::FineStepSettings settings = model_settings(s);
  const eadreg::KdTree3f tree(s.target.levels[1].points);
  const auto run = [&](const eadreg::RobustKabschOptions& last) {
    settings.last_step_solve = last;
    std::mt19937_64 rng(5);
    return eadreg::AutoregressiveDdimRefiner{}.refine_level(s.source.levels[1].ref(), s.target.levels[1].ref(), tree,
                                                            perturbed(s.T_truth), s.model->fine(), scheduler, settings, rng);
  };
  const eadreg::FineLevelResult plain = run({0, 0.3});
  const eadreg::FineLevelResult reweighted = run({3, 0.3});
  REQUIRE(plain.step_transforms.size() == reweighted.step_transforms.size());
  REQUIRE(plain.step_transforms.size() >= 2);
  for (std::size_t i = 0; i + 1 < plain.step_transforms.size(); ++i) CHECK(plain.step_transforms[i] == reweighted.step_transforms[i]);
  CHECK((plain.T_target_source - reweighted.T_target_source).cwiseAbs().maxCoeff() > 1e-6);
  CHECK(reweighted.T_target_source == reweighted.step_transforms.back());
}
