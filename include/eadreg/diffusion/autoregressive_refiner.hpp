#pragma once
// The fine stage (paper section 3.3, Algorithm 1): S DDIM steps per fine
// level. The K nearest target superpoints in 3D of the source warped by the
// level's starting transform are selected once (eq. 11), so that row k of
// C_t names the same target at every step and C_t stays the state of one
// denoising chain, as in training (eq. 20). Each step re-warps the source
// with the accumulated transform (eq. 13, 15), rebuilds F_G^t on those
// candidates, lets F_f denoise C_t into C^_0 (eq. 10), turns softmax(C^_0)
// into fused points and confidences (eq. 14), solves a weighted SVD for the
// step's transform, and moves C_t to the next timestep (lines 9-10). The
// level's last solve may be re-weighted against outliers
// (solver/robust_kabsch.hpp).
#include <random>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/correspondence/candidates.hpp"
#include "eadreg/correspondence/features.hpp"
#include "eadreg/diffusion/ddim.hpp"
#include "eadreg/nn/correspondence_net.hpp"
#include "eadreg/nn/layers.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/solver/robust_kabsch.hpp"

namespace eadreg {

struct FineLevelResult {
  Transform T_target_source = Transform::Identity();  ///< after the last step
  std::vector<Transform> step_transforms;             ///< accumulated transform after each step (eq. 15)
  std::vector<Eigen::MatrixXf> step_denoised;         ///< C^_0 of each step (K x N), for inspection and parity tests
  Eigen::VectorXf confidence;                         ///< per source superpoint, of the last step
  double mean_confidence = 0.0;                       ///< of the last step
  bool degenerate = false;                            ///< a step's solver failed; the level stopped there
  std::string message;
};

/// What F_f is shown as C_t. `denoised` is Algorithm 1; the other two blind
/// the network to its diffusion state (ablations, docs/ablations.md).
enum class FineState { denoised, zero, fresh_noise };

inline FineState fine_state_from_string(const std::string& name) {
  if (name == "real") return FineState::denoised;
  if (name == "zero") return FineState::zero;
  if (name == "noise") return FineState::fresh_noise;
  throw invalid_argument("fine state must be real, zero or noise, got '" + name + "'");
}

struct FineStepSettings {
  int K = 3;
  int sampling_steps = 3;       ///< S
  double eta = 0.0;             ///< 0 = deterministic DDIM
  int time_embedding_dim = 16;
  float logit_scale = 1.0f;
  FineState state = FineState::denoised;
  RobustKabschOptions last_step_solve{};  ///< the solve of the level's last step; iterations 0: eq. 14 alone
  int threads = 1;  ///< OpenMP threads for F_f; any count gives the same answer
};

/// One fine level of Algorithm 1. `target_tree` indexes target.points.
class AutoregressiveDdimRefiner {
 public:
  /// Draws C_T ~ N(0, I) (line 1) from `rng` and runs the level.
  FineLevelResult refine_level(const SuperpointsRef& source, const SuperpointsRef& target, const KdTree3f& target_tree,
                               const Transform& T_initial, const CorrespondenceNet& denoiser,
                               const DdimScheduler& scheduler, const FineStepSettings& settings,
                               std::mt19937_64& rng) const {
    const Eigen::MatrixXf x_T = DdimScheduler::standard_normal(settings.K, source.points.cols(), rng);
    return refine_level_from(source, target, target_tree, T_initial, x_T, denoiser, scheduler, settings, rng);
  }

  /// The level from a given C_T (K x N); `rng` serves η > 0 and the
  /// fresh-noise ablation only.
  FineLevelResult refine_level_from(const SuperpointsRef& source, const SuperpointsRef& target,
                                    const KdTree3f& target_tree, const Transform& T_initial, const Eigen::MatrixXf& x_T,
                                    const CorrespondenceNet& denoiser, const DdimScheduler& scheduler,
                                    const FineStepSettings& settings, std::mt19937_64& rng) const {
    const Eigen::Index N = source.points.cols();
    const Eigen::Index K = settings.K;
    const Eigen::Index E = settings.time_embedding_dim;
    if (x_T.rows() != K || x_T.cols() != N) {
      throw invalid_argument("AutoregressiveDdimRefiner: C_T must be " + std::to_string(K) + " x " + std::to_string(N) +
                             ", got " + std::to_string(x_T.rows()) + " x " + std::to_string(x_T.cols()));
    }
    const std::vector<int> timesteps = scheduler.sampling_timesteps(settings.sampling_steps);
    FineLevelResult result;
    Transform T = T_initial;
    // Candidates once per level (eq. 11 at the starting transform).
    const Candidates candidates =
        spatial_candidates(transform_points(T, source.points), target_tree, static_cast<std::size_t>(K));
    Eigen::MatrixXf x_t = x_T;
    for (std::size_t s = 0; s < timesteps.size(); ++s) {
      const int t = timesteps[s];
      const int t_prev = s + 1 < timesteps.size() ? timesteps[s + 1] : -1;
      const Points3f warped = transform_points(T, source.points);
      const SuperpointsRef warped_ref{warped, source.descriptors, source.uncertainties};
      const Eigen::MatrixXf features = fine_features(warped_ref, target, candidates);
      // Input columns: [C_t (1), time embedding (E), F_G^t, F_D].
      Eigen::MatrixXf input(1 + E + features.rows(), N * K);
      if (settings.state == FineState::denoised) {
        input.row(0) = Eigen::Map<const Eigen::RowVectorXf>(x_t.data(), N * K);
      } else if (settings.state == FineState::zero) {
        input.row(0).setZero();
      } else {
        const Eigen::MatrixXf fresh = DdimScheduler::standard_normal(K, N, rng);
        input.row(0) = Eigen::Map<const Eigen::RowVectorXf>(fresh.data(), N * K);
      }
      input.middleRows(1, E) = sinusoidal_time_embedding(t, E).replicate(1, N * K);
      input.bottomRows(features.rows()) = features;
      const CorrespondenceOutput out = denoiser.forward(input, K, settings.logit_scale, settings.threads);
      Points3f fused = Points3f::Zero(3, N);
      for (Eigen::Index i = 0; i < N; ++i)
        for (Eigen::Index k = 0; k < K; ++k) fused.col(i) += out.weights(k, i) * target.points.col(candidates.target_indices(k, i));
      const bool last_step = s + 1 == timesteps.size();
      const WeightedKabschResult step = robust_weighted_kabsch(warped, fused, out.confidence.cast<double>(),
                                                               last_step ? settings.last_step_solve : RobustKabschOptions{});
      if (!step.ok()) {
        result.degenerate = true;
        result.message = std::string("fine step solver: ") + to_string(step.status);
        break;
      }
      T = step.T_target_source * T;  // eq. 15: the history product
      result.step_transforms.push_back(T);
      result.step_denoised.push_back(out.logits);
      result.confidence = out.confidence;
      result.mean_confidence = out.confidence.mean();
      x_t = scheduler.step(x_t, out.logits, t, t_prev, settings.eta, rng);  // lines 9-10
    }
    result.T_target_source = T;
    return result;
  }
};

/// The paper's "only coarse" ablation: no fine stage.
struct NullRefiner {
  FineLevelResult refine_level(const SuperpointsRef&, const SuperpointsRef&, const KdTree3f&, const Transform& T_initial,
                               const CorrespondenceNet&, const DdimScheduler&, const FineStepSettings&,
                               std::mt19937_64&) const {
    FineLevelResult result;
    result.T_target_source = T_initial;
    return result;
  }
};

}  // namespace eadreg
