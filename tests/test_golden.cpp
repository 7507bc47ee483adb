// Parity between the PyTorch training code and the C++ inference: golden
// vectors written by training/eadreg_train/export.py (one pair through both
// stages, with every intermediate) replayed through the C++ candidates,
// feature tensors, networks and solver. Agreement: <= 1e-5 relative.
//
// The golden file is $EADREG_GOLDEN (the training smoke test sets it) or the
// shipped models/eadreg-fpfh.golden.eadw (the FPFH model); the model is the same path without
// ".golden". A missing file fails the test: the shipped one is part of the
// repository.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <string>

#include <eadreg/correspondence/candidates.hpp>
#include <eadreg/correspondence/features.hpp>
#include <eadreg/diffusion/autoregressive_refiner.hpp>
#include <eadreg/features/learned_backbone.hpp>
#include <eadreg/nn/layers.hpp>
#include <eadreg/pipeline/model.hpp>
#include <eadreg/solver/weighted_kabsch.hpp>

namespace {

std::string golden_path() {
  if (const char* env = std::getenv("EADREG_GOLDEN")) return env;
  return std::string(EADREG_SOURCE_DIR) + "/models/eadreg-fpfh.golden.eadw";
}

/// Largest |a - b| relative to the largest |b| (or 1 for tiny tensors).
double relative_error(const Eigen::MatrixXf& a, const Eigen::MatrixXf& b) {
  REQUIRE(a.rows() == b.rows());
  REQUIRE(a.cols() == b.cols());
  const double scale = std::max(1.0, static_cast<double>(b.cwiseAbs().maxCoeff()));
  return static_cast<double>((a - b).cwiseAbs().maxCoeff()) / scale;
}

struct Level {
  eadreg::Points3f points;
  eadreg::Descriptors descriptors;
  Eigen::VectorXf uncertainties;
  eadreg::SuperpointsRef ref() const { return {points, descriptors, uncertainties}; }
};

Level level(const eadreg::WeightsFile& g, const std::string& side, int l) {
  const std::string p = side + "." + std::to_string(l) + ".";
  return {g.matrix(p + "xyz").transpose(), g.matrix(p + "desc").transpose(), g.vector(p + "unc")};
}

/// Python's candidate ids (N x K, as floats) for the sources in `sources`.
eadreg::Candidates candidates_from(const Eigen::MatrixXf& ids, const std::vector<std::uint32_t>& sources,
                                   const std::vector<std::uint32_t>& kept_targets) {
  eadreg::Candidates c;
  c.source_indices = sources;
  c.kept_target_indices = kept_targets;
  c.target_indices.resize(ids.cols(), static_cast<Eigen::Index>(sources.size()));
  c.squared_distances.setZero(ids.cols(), static_cast<Eigen::Index>(sources.size()));
  for (std::size_t i = 0; i < sources.size(); ++i)
    for (Eigen::Index k = 0; k < ids.cols(); ++k)
      c.target_indices(k, static_cast<Eigen::Index>(i)) = static_cast<std::uint32_t>(ids(sources[i], k));
  return c;
}

/// Columns s*K + k of a python (C, N*K) tensor for the sources s in `sources`.
Eigen::MatrixXf columns_of(const Eigen::MatrixXf& all, const std::vector<std::uint32_t>& sources, Eigen::Index K) {
  Eigen::MatrixXf out(all.rows(), static_cast<Eigen::Index>(sources.size()) * K);
  for (std::size_t i = 0; i < sources.size(); ++i)
    out.middleCols(static_cast<Eigen::Index>(i) * K, K) = all.middleCols(sources[i] * K, K);
  return out;
}

}  // namespace

TEST_CASE("golden vectors from training replay through the C++ stages", "[golden]") {
  const std::string path = golden_path();
  INFO("golden vectors: " << path);
  REQUIRE(std::ifstream(path).good());
  const std::string suffix = ".golden.eadw";
  REQUIRE(path.size() > suffix.size());
  const std::string model_path = path.substr(0, path.size() - suffix.size()) + ".eadw";
  const eadreg::WeightsFile g = eadreg::WeightsFile::load(path);
  const auto model = eadreg::Model::load(model_path);
  const auto K = static_cast<Eigen::Index>(g.get_int("coarse_k"));

  // Coarse stage (eq. 3-9).
  const Level src = level(g, "src", 0), tgt = level(g, "tgt", 0);
  const Eigen::VectorXf src_keep = g.vector("src.keep"), tgt_keep = g.vector("tgt.keep");
  std::vector<bool> smask, tmask;
  for (Eigen::Index i = 0; i < src_keep.size(); ++i) smask.push_back(src_keep(i) > 0.5f);
  for (Eigen::Index i = 0; i < tgt_keep.size(); ++i) tmask.push_back(tgt_keep(i) > 0.5f);
  const eadreg::Candidates ours = eadreg::descriptor_candidates(src.descriptors, tgt.descriptors, K, smask, tmask);
  // Near-ties in descriptor distance may order differently in float, so the
  // candidates are compared by distance (as the search tests do), not by id.
  const Eigen::MatrixXf python_ids = g.matrix("coarse.candidates");
  double worst = 0.0;
  for (std::size_t i = 0; i < ours.source_indices.size(); ++i) {
    const auto s = static_cast<Eigen::Index>(ours.source_indices[i]);
    for (Eigen::Index k = 0; k < K; ++k) {
      const double d_ours = (src.descriptors.col(s) - tgt.descriptors.col(ours.target_indices(k, static_cast<Eigen::Index>(i)))).cast<double>().squaredNorm();
      const double d_python = (src.descriptors.col(s) - tgt.descriptors.col(static_cast<Eigen::Index>(python_ids(s, k)))).cast<double>().squaredNorm();
      worst = std::max(worst, std::abs(d_ours - d_python));
    }
  }
  CHECK(worst <= 1e-5);

  const eadreg::Candidates theirs = candidates_from(python_ids, ours.source_indices, ours.kept_target_indices);
  const Eigen::MatrixXf features = eadreg::coarse_features(src.ref(), tgt.ref(), theirs);
  {
    // Python stored the columns of its first sources only (file size).
    const Eigen::MatrixXf head = g.matrix("coarse.input_head");
    std::vector<std::uint32_t> head_sources;
    std::vector<Eigen::Index> positions;
    for (std::size_t i = 0; i < ours.source_indices.size(); ++i)
      if (static_cast<Eigen::Index>(ours.source_indices[i] + 1) * K <= head.cols()) {
        head_sources.push_back(ours.source_indices[i]);
        positions.push_back(static_cast<Eigen::Index>(i));
      }
    REQUIRE(!head_sources.empty());
    Eigen::MatrixXf ours_head(features.rows(), static_cast<Eigen::Index>(positions.size()) * K);
    for (std::size_t j = 0; j < positions.size(); ++j)
      ours_head.middleCols(static_cast<Eigen::Index>(j) * K, K) = features.middleCols(positions[j] * K, K);
    CHECK(relative_error(ours_head, columns_of(head, head_sources, K)) <= 1e-5);
  }
  const eadreg::CorrespondenceOutput coarse = model->coarse().forward(features, K);
  const auto rows_of = [&](const Eigen::MatrixXf& nk) {  // python (N, K) -> K x N' for kept sources
    Eigen::MatrixXf out(K, static_cast<Eigen::Index>(ours.source_indices.size()));
    for (std::size_t i = 0; i < ours.source_indices.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = nk.row(ours.source_indices[i]).transpose();
    return out;
  };
  CHECK(relative_error(coarse.logits, rows_of(g.matrix("coarse.logits"))) <= 1e-5);
  CHECK(relative_error(coarse.weights, rows_of(g.matrix("coarse.weights"))) <= 1e-5);
  Eigen::VectorXf python_confidence(static_cast<Eigen::Index>(ours.source_indices.size()));
  const Eigen::VectorXf all_confidence = g.vector("coarse.confidence");
  for (std::size_t i = 0; i < ours.source_indices.size(); ++i) python_confidence(static_cast<Eigen::Index>(i)) = all_confidence(ours.source_indices[i]);
  CHECK(relative_error(coarse.confidence, python_confidence) <= 1e-5);

  eadreg::Points3f kept_points(3, theirs.size()), fused = eadreg::Points3f::Zero(3, theirs.size());
  for (Eigen::Index i = 0; i < theirs.size(); ++i) {
    kept_points.col(i) = src.points.col(theirs.source_indices[static_cast<std::size_t>(i)]);
    for (Eigen::Index k = 0; k < K; ++k) fused.col(i) += coarse.weights(k, i) * tgt.points.col(theirs.target_indices(k, i));
  }
  const eadreg::WeightedKabschResult T_coarse = eadreg::weighted_kabsch(kept_points, fused, coarse.confidence.cast<double>());
  REQUIRE(T_coarse.ok());
  const Eigen::Matrix4d python_T_coarse = g.matrix("coarse.T").cast<double>();
  CHECK((T_coarse.T_target_source - python_T_coarse).cwiseAbs().maxCoeff() <= 1e-4 * std::max(1.0, python_T_coarse.cwiseAbs().maxCoeff()));

  // Every step of Algorithm 1 at the first fine level from python's coarse
  // transform: candidates selected once, then S steps.
  const Level fsrc = level(g, "src", 1), ftgt = level(g, "tgt", 1);
  const auto Kf = static_cast<Eigen::Index>(g.get_int("fine_k"));
  const eadreg::Points3f start_warped = eadreg::transform_points(python_T_coarse, fsrc.points);
  const eadreg::Candidates fine_ours = eadreg::spatial_candidates(start_warped, ftgt.points, static_cast<std::size_t>(Kf));
  const Eigen::MatrixXf fine_ids = g.matrix("fine.candidates");
  double fine_worst = 0.0;
  for (Eigen::Index i = 0; i < fine_ours.size(); ++i)
    for (Eigen::Index k = 0; k < Kf; ++k) {
      const double d_ours = (start_warped.col(i) - ftgt.points.col(fine_ours.target_indices(k, i))).cast<double>().norm();
      const double d_python = (start_warped.col(i) - ftgt.points.col(static_cast<Eigen::Index>(fine_ids(i, k)))).cast<double>().norm();
      fine_worst = std::max(fine_worst, std::abs(d_ours - d_python));
    }
  CHECK(fine_worst <= 1e-4);  // metres
  std::vector<std::uint32_t> all_sources(static_cast<std::size_t>(start_warped.cols()));
  for (std::size_t i = 0; i < all_sources.size(); ++i) all_sources[i] = static_cast<std::uint32_t>(i);
  std::vector<std::uint32_t> all_targets(static_cast<std::size_t>(ftgt.points.cols()));
  for (std::size_t i = 0; i < all_targets.size(); ++i) all_targets[i] = static_cast<std::uint32_t>(i);
  const eadreg::Candidates fine_theirs = candidates_from(fine_ids, all_sources, all_targets);
  const Eigen::Index E = model->hyper().time_embedding_dim;
  const auto steps = static_cast<int>(g.get_int("fine.steps"));
  REQUIRE(steps == model->hyper().sampling_steps);
  Eigen::Matrix4d python_T_step = python_T_coarse;
  for (int s = 0; s < steps; ++s) {
    // Each step replayed from python's inputs (its C_t and the transform so far).
    INFO("fine step " << s);
    const std::string p = "fine." + std::to_string(s) + ".";
    const eadreg::Points3f warped = eadreg::transform_points(python_T_step, fsrc.points);
    const eadreg::SuperpointsRef warped_ref{warped, fsrc.descriptors, fsrc.uncertainties};
    const Eigen::MatrixXf fine_features = eadreg::fine_features(warped_ref, ftgt.ref(), fine_theirs);
    const Eigen::MatrixXf x_t = g.matrix(p + "x_t").transpose();  // K x N
    Eigen::MatrixXf input(1 + E + fine_features.rows(), fine_features.cols());
    input.row(0) = Eigen::Map<const Eigen::RowVectorXf>(x_t.data(), x_t.size());
    input.middleRows(1, E) = eadreg::sinusoidal_time_embedding(static_cast<double>(g.get_int(p + "timestep")), E).replicate(1, input.cols());
    input.bottomRows(fine_features.rows()) = fine_features;
    const eadreg::CorrespondenceOutput fine = model->fine().forward(input, Kf, static_cast<float>(model->hyper().fine_logit_scale));
    CHECK(relative_error(fine.logits, g.matrix(p + "c0").transpose()) <= 1e-5);
    CHECK(relative_error(fine.confidence, g.vector(p + "confidence")) <= 1e-5);
    eadreg::Points3f fine_fused = eadreg::Points3f::Zero(3, warped.cols());
    for (Eigen::Index i = 0; i < warped.cols(); ++i)
      for (Eigen::Index k = 0; k < Kf; ++k) fine_fused.col(i) += fine.weights(k, i) * ftgt.points.col(fine_theirs.target_indices(k, i));
    const eadreg::WeightedKabschResult step = eadreg::weighted_kabsch(warped, fine_fused, fine.confidence.cast<double>());
    REQUIRE(step.ok());
    const Eigen::Matrix4d T_fine = step.T_target_source * python_T_step;
    python_T_step = g.matrix(p + "T").cast<double>();
    CHECK((T_fine - python_T_step).cwiseAbs().maxCoeff() <= 1e-4 * std::max(1.0, python_T_step.cwiseAbs().maxCoeff()));
  }

  // The whole level through AutoregressiveDdimRefiner from python's C_T: the
  // DDIM updates between steps included.
  const eadreg::DdimScheduler scheduler(model->hyper().training_steps,
                                        eadreg::noise_schedule_from_string(model->hyper().noise_schedule));
  eadreg::FineStepSettings settings;
  settings.K = static_cast<int>(Kf);
  settings.sampling_steps = steps;
  settings.eta = 0.0;
  settings.time_embedding_dim = static_cast<int>(E);
  settings.logit_scale = static_cast<float>(model->hyper().fine_logit_scale);
  std::mt19937_64 rng(0);
  const eadreg::KdTree3f target_tree(ftgt.points);
  const eadreg::FineLevelResult level_result = eadreg::AutoregressiveDdimRefiner{}.refine_level_from(
      fsrc.ref(), ftgt.ref(), target_tree, python_T_coarse, g.matrix("fine.0.x_t").transpose(), model->fine(), scheduler,
      settings, rng);
  REQUIRE(level_result.step_transforms.size() == static_cast<std::size_t>(steps));
  for (int s = 0; s < steps; ++s) {
    INFO("refiner step " << s);
    const std::string p = "fine." + std::to_string(s) + ".";
    const Eigen::Matrix4d python_T = g.matrix(p + "T").cast<double>();
    CHECK((level_result.step_transforms[static_cast<std::size_t>(s)] - python_T).cwiseAbs().maxCoeff() <=
          1e-4 * std::max(1.0, python_T.cwiseAbs().maxCoeff()));
    CHECK(relative_error(level_result.step_denoised[static_cast<std::size_t>(s)], g.matrix(p + "c0").transpose()) <= 1e-4);
  }
}

namespace {
/// Golden vectors of a model with the learned backbone: $EADREG_GOLDEN when
/// it holds backbone vectors, else the shipped models/eadreg.golden.eadw.
std::string learned_golden_path() {
  if (const char* env = std::getenv("EADREG_GOLDEN")) {
    if (std::ifstream(env).good() && eadreg::WeightsFile::load(env).has_tensor("backbone_golden.dense")) return env;
  }
  return std::string(EADREG_SOURCE_DIR) + "/models/eadreg.golden.eadw";
}

eadreg::NeighbourTable table_from(const Eigen::MatrixXf& rows_by_candidate) {  // python (M, k) as floats
  return rows_by_candidate.transpose().cast<std::uint32_t>();
}
}  // namespace

TEST_CASE("golden vectors of the learned backbone replay through the C++ backbone", "[golden][backbone]") {
  const std::string path = learned_golden_path();
  INFO("backbone golden vectors: " << path);
  // Shipped with the model: a missing file is a failure, not a skip.
  REQUIRE(std::ifstream(path).good());
  const std::string suffix = ".golden.eadw";
  REQUIRE(path.size() > suffix.size());
  const eadreg::WeightsFile g = eadreg::WeightsFile::load(path);
  const eadreg::WeightsFile model = eadreg::WeightsFile::load(path.substr(0, path.size() - suffix.size()) + ".eadw");
  REQUIRE(model.version() == 2);
  const eadreg::BackboneNet net = eadreg::BackboneNet::from_weights(model);
  const eadreg::Points3f dense = g.matrix("backbone_golden.dense").transpose();

  // The graph the dump computed (FPS candidates, kNN tables) is the one the
  // pipeline computes at run time.
  const eadreg::KdTree3f tree(dense);
  const eadreg::BackboneGraph ours = eadreg::backbone_graph(dense, tree, net.candidates(), net.local_k(), net.context_k());
  const Eigen::VectorXf cand = g.vector("backbone_golden.cand");
  REQUIRE(static_cast<Eigen::Index>(ours.candidates.size()) == cand.size());
  std::size_t same = 0;
  for (Eigen::Index i = 0; i < cand.size(); ++i) same += ours.candidates[static_cast<std::size_t>(i)] == static_cast<std::uint32_t>(cand(i));
  CHECK(same == ours.candidates.size());
  CHECK((ours.local == table_from(g.matrix("backbone_golden.local"))));
  CHECK((ours.context == table_from(g.matrix("backbone_golden.context"))));

  // The network on Python's tables: descriptors and sigma to 1e-5.
  eadreg::BackboneGraph theirs;
  for (Eigen::Index i = 0; i < cand.size(); ++i) theirs.candidates.push_back(static_cast<std::uint32_t>(cand(i)));
  theirs.candidate_points.resize(3, cand.size());
  for (Eigen::Index i = 0; i < cand.size(); ++i) theirs.candidate_points.col(i) = dense.col(theirs.candidates[static_cast<std::size_t>(i)]);
  theirs.local = table_from(g.matrix("backbone_golden.local"));
  theirs.context = table_from(g.matrix("backbone_golden.context"));
  const eadreg::BackboneOutput out = net.forward(dense, theirs);
  CHECK(relative_error(out.descriptors.transpose(), g.matrix("backbone_golden.descriptors")) <= 1e-5);
  CHECK(relative_error(out.sigma, g.vector("backbone_golden.sigma")) <= 1e-5);
}
