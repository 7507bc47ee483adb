// The learned backbone (nn/backbone_net.hpp, features/learned_backbone.hpp):
// its batched forward pass against a direct per-neighbour evaluation, the
// checks on its tensors, and its place in the pipeline beside FPFH.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <string>

#include <eadreg/eadreg.hpp>
#include <eadreg/features/learned_backbone.hpp>
#include <eadreg/nn/backbone_net.hpp>

#include "fixture_model.hpp"

namespace {

Eigen::MatrixXf random_matrix(Eigen::Index rows, Eigen::Index cols, std::mt19937& rng, float scale) {
  std::normal_distribution<float> n(0.0f, scale);
  Eigen::MatrixXf m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = n(rng);
  return m;
}

/// Random backbone tensors: local 4->8->12, context (4+12)->10->6, sigma 18->5->1, descriptor D = 7.
void add_backbone(eadreg::WeightsFile& w, std::uint32_t seed, std::int64_t candidates = 64) {
  std::mt19937 rng(seed);
  const auto layer = [&](const std::string& name, Eigen::Index out, Eigen::Index in) {
    w.add_matrix(name + ".weight", random_matrix(out, in, rng, 0.5f));
    w.add_vector(name + ".bias", random_matrix(out, 1, rng, 0.1f).col(0));
  };
  layer("backbone.local.0", 8, 4);
  layer("backbone.local.1", 12, 8);
  layer("backbone.context.0", 10, 16);
  layer("backbone.context.1", 6, 10);
  layer("backbone.sigma.0", 5, 18);
  layer("backbone.sigma.1", 1, 5);
  layer("backbone.descriptor", 7, 18);
  w.set_int("backbone_candidates", candidates);
  w.set_int("backbone_local_k", 6);
  w.set_int("backbone_context_k", 4);
}

eadreg::Points3f random_cloud(Eigen::Index n, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-10.0f, 10.0f);
  eadreg::Points3f p(3, n);
  for (Eigen::Index i = 0; i < n; ++i) p.col(i) << u(rng), u(rng), 0.2f * u(rng);
  return p;
}

Eigen::VectorXf cbr(const eadreg::WeightsFile& w, const std::string& name, const Eigen::VectorXf& x, bool relu) {
  Eigen::VectorXf y = w.matrix(name + ".weight") * x + w.vector(name + ".bias");
  return relu ? Eigen::VectorXf(y.cwiseMax(0.0f)) : y;
}

/// The architecture of docs/detector.md evaluated neighbour by neighbour,
/// without the per-candidate split of the context encoder's first layer.
eadreg::BackboneOutput reference(const eadreg::WeightsFile& w, const eadreg::Points3f& dense, const eadreg::BackboneGraph& g) {
  const Eigen::Index M = g.candidate_points.cols();
  Eigen::MatrixXf f_local(12, M), f_context(6, M);
  for (Eigen::Index i = 0; i < M; ++i) {
    Eigen::VectorXf best = Eigen::VectorXf::Constant(12, -1e30f);
    for (Eigen::Index k = 0; k < g.local.rows(); ++k) {
      Eigen::Vector3f d = dense.col(g.local(k, i)) - g.candidate_points.col(i);
      Eigen::VectorXf x(4);
      x << d, d.norm();
      best = best.cwiseMax(cbr(w, "backbone.local.1", cbr(w, "backbone.local.0", x, true), true));
    }
    f_local.col(i) = best;
  }
  for (Eigen::Index i = 0; i < M; ++i) {
    Eigen::VectorXf best = Eigen::VectorXf::Constant(6, -1e30f);
    for (Eigen::Index k = 0; k < g.context.rows(); ++k) {
      const auto j = static_cast<Eigen::Index>(g.context(k, i));
      Eigen::Vector3f d = g.candidate_points.col(j) - g.candidate_points.col(i);
      Eigen::VectorXf x(16);
      x << d, d.norm(), f_local.col(j);
      best = best.cwiseMax(cbr(w, "backbone.context.1", cbr(w, "backbone.context.0", x, true), true));
    }
    f_context.col(i) = best;
  }
  eadreg::BackboneOutput out;
  out.descriptors.resize(7, M);
  out.sigma.resize(M);
  for (Eigen::Index i = 0; i < M; ++i) {
    Eigen::VectorXf joint(18);
    joint << f_local.col(i), f_context.col(i);
    out.descriptors.col(i) = cbr(w, "backbone.descriptor", joint, false).normalized();
    const float s = cbr(w, "backbone.sigma.1", cbr(w, "backbone.sigma.0", joint, true), false)(0);
    out.sigma(i) = std::log1p(std::exp(s)) + 0.001f;
  }
  return out;
}

}  // namespace

TEST_CASE("BackboneNet's batched forward equals the per-neighbour evaluation", "[backbone]") {
  eadreg::WeightsFile w;
  add_backbone(w, 3, 300);  // 300 candidates: more than two blocks of 128, the last one partial
  const eadreg::BackboneNet net = eadreg::BackboneNet::from_weights(w);
  CHECK(net.dimension() == 7);
  CHECK(net.local_channels() == 12);
  CHECK(net.context_channels() == 6);
  const eadreg::Points3f dense = random_cloud(1000, 5);
  const eadreg::KdTree3f tree(dense);
  const eadreg::BackboneGraph g = eadreg::backbone_graph(dense, tree, net.candidates(), net.local_k(), net.context_k());
  REQUIRE(g.candidates.size() == 300);
  CHECK(g.local.rows() == 6);
  CHECK(g.context.rows() == 4);
  for (Eigen::Index i = 0; i < 300; ++i) CHECK(g.context(0, i) == static_cast<std::uint32_t>(i));  // itself, nearest
  const eadreg::BackboneOutput ours = net.forward(dense, g);
  const eadreg::BackboneOutput ref = reference(w, dense, g);
  CHECK((ours.descriptors - ref.descriptors).cwiseAbs().maxCoeff() < 1e-5f);
  CHECK((ours.sigma - ref.sigma).cwiseAbs().maxCoeff() < 1e-5f * ref.sigma.cwiseAbs().maxCoeff());
  CHECK((ours.descriptors.colwise().norm().array() - 1.0f).abs().maxCoeff() < 1e-5f);
  CHECK(ours.sigma.minCoeff() > 0.001f);
}

TEST_CASE("backbone_graph gives the same graph from a tree in leaf order", "[backbone]") {
  // The pipeline's trees store their points in leaf order, and the graph then
  // walks the candidates in the dense cloud's order; a plain tree over the
  // same points walks them in 1 m cells. The tables must not depend on it.
  const std::unique_ptr<eadreg::KdTree3f> leaf_ordered = eadreg::spatially_ordered_tree(random_cloud(3000, 6));
  REQUIRE(leaf_ordered->in_leaf_order());
  const eadreg::Points3f& dense = leaf_ordered->points();
  const eadreg::KdTree3f plain(dense);
  REQUIRE_FALSE(plain.in_leaf_order());
  const eadreg::BackboneGraph walked = eadreg::backbone_graph(dense, *leaf_ordered, 400, 16, 8);
  const eadreg::BackboneGraph cells = eadreg::backbone_graph(dense, plain, 400, 16, 8);
  CHECK(walked.candidates == cells.candidates);
  CHECK((walked.local == cells.local));
  CHECK((walked.local_squared_distances == cells.local_squared_distances));
  CHECK((walked.context == cells.context));
  // Each candidate's context starts with itself and is nearest first.
  for (Eigen::Index i = 0; i < 400; ++i) {
    CHECK(walked.context(0, i) == static_cast<std::uint32_t>(i));
    const Eigen::Vector3f c = walked.candidate_points.col(i);
    for (Eigen::Index r = 1; r < 8; ++r) {
      CHECK((walked.candidate_points.col(walked.context(r - 1, i)) - c).squaredNorm() <=
            (walked.candidate_points.col(walked.context(r, i)) - c).squaredNorm());
    }
  }
}

TEST_CASE("BackboneNet rejects tensors that do not form its architecture", "[backbone]") {
  const auto without = [](const std::string& drop) {
    eadreg::WeightsFile full, w;
    add_backbone(full, 1);
    for (const auto& [key, value] : full.hyper_parameters()) {
      if (key == drop) continue;
      if (const auto* i = std::get_if<std::int64_t>(&value)) w.set_int(key, *i);
    }
    for (const eadreg::Tensor& t : full.tensors()) {
      if (t.name != drop) w.add_tensor(t.name, t.shape, t.values);
    }
    return w;
  };
  CHECK_THROWS_WITH(eadreg::BackboneNet::from_weights(without("backbone.local.0.weight")),
                    Catch::Contains("backbone.local.0.weight") && Catch::Contains("found no tensor"));
  CHECK_THROWS_WITH(eadreg::BackboneNet::from_weights(without("backbone.descriptor.bias")), Catch::Contains("backbone.descriptor.bias"));
  CHECK_THROWS_WITH(eadreg::BackboneNet::from_weights(without("backbone_local_k")), Catch::Contains("backbone_local_k"));
  {
    eadreg::WeightsFile w = without("");
    w.add_tensor("backbone.local.7.weight", {1, 1}, {1.0f});  // a gap in the numbering
    CHECK_THROWS_WITH(eadreg::BackboneNet::from_weights(w), Catch::Contains("'backbone.local.7.weight'"));
  }
  {
    eadreg::WeightsFile w;
    std::mt19937 rng(2);
    add_backbone(w, 2);
    eadreg::WeightsFile bad;
    for (const eadreg::Tensor& t : w.tensors()) {
      if (t.name == "backbone.context.0.weight") {
        bad.add_matrix(t.name, random_matrix(10, 15, rng, 1.0f));  // 4 + 12 inputs expected
      } else {
        bad.add_tensor(t.name, t.shape, t.values);
      }
    }
    for (const char* k : {"backbone_candidates", "backbone_local_k", "backbone_context_k"}) bad.set_int(k, w.get_int(k));
    CHECK_THROWS_WITH(eadreg::BackboneNet::from_weights(bad), Catch::Contains("context.0.weight") && Catch::Contains("expected 16"));
  }
  {
    eadreg::WeightsFile w = without("");
    w.set_int("backbone_context_k", 0);
    CHECK_THROWS_WITH(eadreg::BackboneNet::from_weights(w), Catch::Contains("backbone_context_k"));
  }
}

TEST_CASE("backbone_graph and forward reject bad sizes", "[backbone]") {
  const eadreg::Points3f dense = random_cloud(50, 1);
  const eadreg::KdTree3f tree(dense);
  CHECK_THROWS_AS(eadreg::backbone_graph(dense, tree, 51, 4, 4), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::backbone_graph(dense, tree, 20, 4, 21), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::backbone_graph(dense, tree, 20, 0, 4), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::backbone_graph(dense.leftCols(40), tree, 20, 4, 4), eadreg::invalid_argument);
  eadreg::WeightsFile w;
  add_backbone(w, 4, 20);
  const eadreg::BackboneNet net = eadreg::BackboneNet::from_weights(w);
  eadreg::BackboneGraph g = eadreg::backbone_graph(dense, tree, 20, 6, 4);
  g.context(1, 3) = 20;  // outside the candidates
  CHECK_THROWS_WITH(net.forward(dense, g), Catch::Contains("context neighbour"));
  g = eadreg::backbone_graph(dense, tree, 20, 5, 4);  // the net wants 6 local neighbours
  CHECK_THROWS_WITH(net.forward(dense, g), Catch::Contains("neighbour tables"));
}

TEST_CASE("The pipeline picks its superpoints and descriptors from the learned backbone", "[backbone][pipeline]") {
  eadreg::WeightsFile w = eadreg_test::fixture_weights(7);
  w.set_string("descriptor_type", "learned");
  add_backbone(w, 9, 2048);
  const auto model = eadreg::Model::from_weights(w);
  eadreg::PipelineOptions options;
  options.levels = {256, 512, 1024};
  const eadreg::LearnedPipeline pipeline(model, options);
  const eadreg::Points3f cloud = random_cloud(20000, 11);
  const eadreg::CloudFeatures f = pipeline.describe(cloud, 0);
  REQUIRE(f.levels.size() == 3);
  CHECK(f.levels[0].points.cols() == 256);
  CHECK(f.levels[2].points.cols() == 1024);
  for (const eadreg::LevelFeatures& l : f.levels) {
    CHECK(l.descriptors.rows() == 7);
    CHECK(l.descriptors.cols() == l.points.cols());
    CHECK(l.uncertainties.minCoeff() > 0.001f);
    CHECK((l.descriptors.colwise().norm().array() - 1.0f).abs().maxCoeff() < 1e-5f);
  }
  // Superpoints are candidates, and their u is the candidate's sigma.
  const eadreg::BackboneNet& net = *pipeline.descriptor.net;
  const eadreg::BackboneGraph g = eadreg::backbone_graph(f.dense, *f.dense_tree, net.candidates(), net.local_k(), net.context_k());
  const eadreg::BackboneOutput out = net.forward(f.dense, g);
  const eadreg::KdTree3f candidates(g.candidate_points);
  for (Eigen::Index j = 0; j < 20; ++j) {
    const auto [i, d2] = candidates.nearest(f.levels[0].points.col(j));
    CHECK(d2 == 0.0f);
    CHECK(f.levels[0].uncertainties(j) == out.sigma(i));
  }
  // The ground mask's normals: searched when the graph holds fewer neighbours
  // (6) than their cap (32), else from the graph's tables, the same normals.
  for (const std::size_t cap : {32, 5}) {
    eadreg::LearnedPipeline capped(model, options);
    capped.descriptor.normals.neighbourhood.max_neighbours = cap;
    const eadreg::CloudFeatures described = capped.describe(cloud, 0);
    REQUIRE(described.coarse_normals.cols() == 256);
    const eadreg::Points3f searched =
        eadreg::estimate_normals_at(*described.dense_tree, described.levels[0].points, capped.descriptor.normals);
    CHECK((described.coarse_normals - searched).cwiseAbs().maxCoeff() < 1e-6f);
  }

  // Each composition refuses the other's models, and ModelPipeline picks.
  CHECK_THROWS_WITH(eadreg::Pipeline<>(model, options), Catch::Contains("'learned'") && Catch::Contains("'fpfh'"));
  CHECK_THROWS_WITH(eadreg::LearnedPipeline(eadreg::Model::from_weights(eadreg_test::fixture_weights()), options),
                    Catch::Contains("'fpfh' descriptors") && Catch::Contains("'learned'"));
  CHECK(eadreg::ModelPipeline(model, options).learned());
  CHECK_FALSE(eadreg::ModelPipeline(eadreg::Model::from_weights(eadreg_test::fixture_weights()), options).learned());
  // A learned model whose descriptor_dim disagrees with its backbone.
  eadreg::WeightsFile wrong = eadreg_test::fixture_weights(8);
  wrong.set_string("descriptor_type", "learned");
  add_backbone(wrong, 9);
  CHECK_THROWS_WITH(eadreg::LearnedPipeline(eadreg::Model::from_weights(wrong), options), Catch::Contains("8-d"));
}

TEST_CASE("The learned detector's sigma power: the model's, the option's, and bad values", "[backbone][pipeline]") {
  eadreg::WeightsFile w = eadreg_test::fixture_weights(7);
  w.set_string("descriptor_type", "learned");
  add_backbone(w, 9, 2048);
  eadreg::PipelineOptions options;
  options.levels = {256, 512, 1024};
  const eadreg::Points3f cloud = random_cloud(20000, 11);
  const eadreg::LearnedPipeline paper_weights(eadreg::Model::from_weights(w), options);
  CHECK(paper_weights.descriptor.detector_sigma_power == 1.0f);  // absent from the file: the paper's w = 1/(σ + 1e-5)
  const eadreg::CloudFeatures plain = paper_weights.describe(cloud, 0);

  w.set_float("detector_sigma_power", 4.0);
  const eadreg::LearnedPipeline sharp(eadreg::Model::from_weights(w), options);
  CHECK(sharp.descriptor.detector_sigma_power == 4.0f);
  const eadreg::CloudFeatures sharpened = sharp.describe(cloud, 0);
  // A larger power keeps more of the superpoints where σ is small.
  CHECK(sharpened.levels[0].uncertainties.mean() < 0.95f * plain.levels[0].uncertainties.mean());

  // The option overrides the model's power: p = 1 on this model is the plain pick.
  eadreg::PipelineOptions back = options;
  back.detector_sigma_power = 1.0f;
  const eadreg::CloudFeatures overridden = eadreg::LearnedPipeline(eadreg::Model::from_weights(w), back).describe(cloud, 0);
  CHECK(overridden.levels[0].points == plain.levels[0].points);
  CHECK(overridden.levels[0].uncertainties == plain.levels[0].uncertainties);

  for (const float bad : {0.0f, -1.0f, 17.0f, std::numeric_limits<float>::quiet_NaN()}) {
    eadreg::PipelineOptions o = options;
    o.detector_sigma_power = bad;
    CHECK_THROWS_WITH(eadreg::LearnedPipeline(eadreg::Model::from_weights(w), o).check_options(),
                      Catch::Contains("detector_sigma_power"));
    if (std::isnan(bad)) continue;  // a weights file refuses NaN itself
    eadreg::WeightsFile file = w;
    file.set_float("detector_sigma_power", bad);
    CHECK_THROWS_WITH(eadreg::LearnedPipeline(eadreg::Model::from_weights(file), options), Catch::Contains("detector_sigma_power"));
  }
  // FPFH picks its superpoints without σ: the option is refused, not ignored.
  eadreg::PipelineOptions fpfh_options = options;
  fpfh_options.detector_sigma_power = 2.0f;
  CHECK_THROWS_WITH(eadreg::Pipeline<>(eadreg::Model::from_weights(eadreg_test::fixture_weights()), fpfh_options).check_options(),
                    Catch::Contains("learned detector") && Catch::Contains("'fpfh'"));
}
