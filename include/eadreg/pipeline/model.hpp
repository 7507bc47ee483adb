#pragma once
// A loaded EADReg model: the two correspondence networks (F_c, F_f) and the
// hyper-parameters they were trained with, read from one weights file. It is
// immutable after loading, so any number of threads may share one instance.
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/correspondence/features.hpp"
#include "eadreg/nn/correspondence_net.hpp"
#include "eadreg/nn/weights_file.hpp"

namespace eadreg {

/// Hyper-parameters stored in the weights file (docs/weights-format.md).
struct ModelHyperParameters {
  std::vector<std::size_t> levels;  ///< superpoints per level, coarse first
  int coarse_k = 8;
  int fine_k = 3;
  int sampling_steps = 3;           ///< S
  int training_steps = 1000;        ///< T
  std::string noise_schedule = "cosine";
  double ddim_eta = 0.0;
  int time_embedding_dim = 16;
  std::string descriptor_type = "fpfh";
  int descriptor_dim = 33;
  double fine_logit_scale = 1.0;    ///< softmax(scale * C^_0) gives the fine weights (eq. 14)
  /// The superpoint verifier's thresholds calibrated for this model
  /// (training/calibrate_verifier.py, docs/result.md); negative: not calibrated.
  double verify_min_fine_confidence = -1.0;
  double verify_min_inlier_ratio = -1.0;
  double verify_min_structure_ratio = -1.0;
  double verify_min_weak_direction = -1.0;
};

class Model {
 public:
  /// Reads and validates a weights file; throws format_error on any fault.
  static std::shared_ptr<const Model> load(const std::string& path) { return from_weights(WeightsFile::load(path)); }

  static std::shared_ptr<const Model> from_weights(WeightsFile file) {
    return std::shared_ptr<const Model>(new Model(std::move(file)));
  }

  const ModelHyperParameters& hyper() const { return hyper_; }
  const CorrespondenceNet& coarse() const { return coarse_; }
  const CorrespondenceNet& fine() const { return fine_; }
  const WeightsFile& weights() const { return file_; }

 private:
  explicit Model(WeightsFile file)
      : file_(std::move(file)),
        coarse_(CorrespondenceNet::from_weights(file_, "coarse")),
        fine_(CorrespondenceNet::from_weights(file_, "fine")) {
    const auto& f = file_;
    for (std::int64_t n : f.get_int_list("levels")) {
      if (n < 1) throw format_error(f.name() + ": levels: expected positive superpoint counts, found " + std::to_string(n));
      hyper_.levels.push_back(static_cast<std::size_t>(n));
    }
    if (hyper_.levels.size() < 2) {
      throw format_error(f.name() + ": levels: expected a coarse and at least one fine level, found " +
                         std::to_string(hyper_.levels.size()));
    }
    hyper_.coarse_k = static_cast<int>(f.get_int("coarse_k"));
    hyper_.fine_k = static_cast<int>(f.get_int("fine_k"));
    hyper_.sampling_steps = static_cast<int>(f.get_int("sampling_steps"));
    hyper_.training_steps = static_cast<int>(f.get_int("training_steps"));
    hyper_.noise_schedule = f.get_string("noise_schedule");
    hyper_.ddim_eta = f.get_float("ddim_eta");
    hyper_.time_embedding_dim = static_cast<int>(f.get_int("time_embedding_dim"));
    hyper_.descriptor_type = f.get_string("descriptor_type");
    hyper_.descriptor_dim = static_cast<int>(f.get_int("descriptor_dim"));
    hyper_.fine_logit_scale = f.get_float("fine_logit_scale", 1.0);
    hyper_.verify_min_fine_confidence = f.get_float("verify_min_fine_confidence", -1.0);
    hyper_.verify_min_inlier_ratio = f.get_float("verify_min_inlier_ratio", -1.0);
    hyper_.verify_min_structure_ratio = f.get_float("verify_min_structure_ratio", -1.0);
    hyper_.verify_min_weak_direction = f.get_float("verify_min_weak_direction", -1.0);
    const auto layout = f.get_int("feature_layout_version");
    if (layout != kFeatureLayoutVersion) {
      throw format_error(f.name() + ": feature_layout_version: expected " + std::to_string(kFeatureLayoutVersion) +
                         ", found " + std::to_string(layout));
    }
    const Eigen::Index D = hyper_.descriptor_dim;
    if (coarse_.input_channels() != coarse_feature_channels(D)) {
      throw format_error(f.name() + ": coarse.trunk.0.weight: expected " + std::to_string(coarse_feature_channels(D)) +
                         " input channels for descriptor_dim " + std::to_string(D) + ", found " +
                         std::to_string(coarse_.input_channels()));
    }
    const Eigen::Index fine_in = 1 + hyper_.time_embedding_dim + fine_feature_channels(D);
    if (fine_.input_channels() != fine_in) {
      throw format_error(f.name() + ": fine.trunk.0.weight: expected " + std::to_string(fine_in) +
                         " input channels (1 + time_embedding_dim + fine features), found " +
                         std::to_string(fine_.input_channels()));
    }
  }

  WeightsFile file_;
  CorrespondenceNet coarse_;
  CorrespondenceNet fine_;
  ModelHyperParameters hyper_;
};

}  // namespace eadreg
