#pragma once
// Test fixture weights with known values (not the shipped model): a coarse
// predictor whose logit is 20 * (cosine / best cosine), so softmax picks the
// candidate most similar to the source descriptor, and a fine denoiser whose
// logit is -10 * distance, so softmax picks the nearest candidate in 3D.
// Confidences are constant (sigmoid(0) = 0.5). The loop then provably moves
// towards the nearest-neighbour fixpoint, like ICP on superpoints.
#include <eadreg/correspondence/features.hpp>
#include <eadreg/nn/weights_file.hpp>

namespace eadreg_test {

inline eadreg::WeightsFile fixture_weights(int descriptor_dim = 33, int time_dim = 8) {
  namespace L = eadreg::feature_layout;
  const Eigen::Index D = descriptor_dim;
  eadreg::WeightsFile w("fixture-nearest-candidate");
  w.set_int_list("levels", {256, 512, 1024});
  w.set_int("coarse_k", 8);
  w.set_int("fine_k", 3);
  w.set_int("gmm_components", 8);
  w.set_int("bgmm_top_k", 3);
  w.set_int("sampling_steps", 3);
  w.set_int("training_steps", 1000);
  w.set_string("noise_schedule", "cosine");
  w.set_float("ddim_eta", 0.0);
  w.set_int("time_embedding_dim", time_dim);
  w.set_string("descriptor_type", "fpfh");
  w.set_int("descriptor_dim", descriptor_dim);
  w.set_int("feature_layout_version", eadreg::kFeatureLayoutVersion);
  w.set_float("fine_logit_scale", 1.0);

  const auto add_head = [&](const std::string& prefix, Eigen::Index channels, Eigen::Index pick, float gain) {
    Eigen::MatrixXf trunk = Eigen::MatrixXf::Zero(1, channels);
    trunk(0, pick) = 1.0f;  // ReLU(channel): both picked channels are >= 0 where it matters
    w.add_matrix(prefix + ".trunk.0.weight", trunk);
    w.add_vector(prefix + ".trunk.0.bias", Eigen::VectorXf::Zero(1));
    w.add_matrix(prefix + ".logit.weight", Eigen::MatrixXf::Constant(1, 1, gain));
    w.add_vector(prefix + ".logit.bias", Eigen::VectorXf::Zero(1));
    w.add_matrix(prefix + ".confidence.0.weight", Eigen::MatrixXf::Zero(1, 1));
    w.add_vector(prefix + ".confidence.0.bias", Eigen::VectorXf::Zero(1));
  };
  add_head("coarse", eadreg::coarse_feature_channels(D), L::cosine_over_target_max(D), 20.0f);
  add_head("fine", 1 + time_dim + eadreg::fine_feature_channels(D), 1 + time_dim + L::kDistance, -10.0f);
  return w;
}

}  // namespace eadreg_test
