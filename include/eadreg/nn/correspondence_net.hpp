#pragma once
// The correspondence networks: predictor F_c of the coarse stage (eq. 6-8)
// and denoiser F_f of the fine stage (eq. 13). Both are the same shape of
// network, loaded from a weights file under a name prefix ("coarse",
// "fine", ...):
//
//   X (C x N*K) --trunk MLP, ReLU after each layer--> H (H_dim x N*K)
//   H --logit layer (out 1)--> logits (1 x N*K) --softmax over K--> w (K x N)
//   fused_i = sum_k w_ik H_ik (H_dim x N) --confidence MLP--> sigmoid --> c (N)
//
// For F_f the raw logits are the denoised correspondence C^_0 of Algorithm 1
// line 5. Every size comes from the file's tensor shapes; layer counts are
// discovered from the tensor names (docs/weights-format.md).
#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/parallel.hpp"
#include "eadreg/nn/layers.hpp"
#include "eadreg/nn/weights_file.hpp"

namespace eadreg {

/// What one forward pass returns; column i belongs to source point i.
struct CorrespondenceOutput {
  Eigen::MatrixXf logits;      ///< K x N raw scores (F_f: the denoised C^_0)
  Eigen::MatrixXf weights;     ///< K x N softmax over each column (eq. 6 / 13)
  Eigen::VectorXf confidence;  ///< N values in (0, 1) (eq. 8)
};

/// A loaded F_c or F_f. forward() is const and keeps its work buffers local,
/// so several threads may share one instance.
class CorrespondenceNet {
 public:
  /// Builds the network from the tensors `<prefix>.trunk.<i>.{weight,bias}`,
  /// `<prefix>.logit.{weight,bias}` and `<prefix>.confidence.<i>.{weight,bias}`.
  /// format_error when a tensor is missing, mis-shaped, unexpected under the
  /// prefix, or when consecutive layers do not fit together.
  static CorrespondenceNet from_weights(const WeightsFile& file, const std::string& prefix) {
    if (prefix.empty()) throw invalid_argument("CorrespondenceNet: empty tensor name prefix");
    CorrespondenceNet net;
    net.prefix_ = prefix;
    std::vector<std::string> expected;
    const auto load_stack = [&](const std::string& part) {
      std::vector<Linear> layers;
      while (file.has_tensor(prefix + "." + part + "." + std::to_string(layers.size()) + ".weight")) {
        const std::string layer = prefix + "." + part + "." + std::to_string(layers.size());
        layers.push_back(Linear::from_weights(file, layer));
        expected.push_back(layer + ".weight");
        expected.push_back(layer + ".bias");
      }
      if (layers.empty()) {
        throw format_error(file.name() + ": tensor '" + prefix + "." + part +
                           ".0.weight': expected the first layer of the network's " + part +
                           ", found no tensor of that name");
      }
      return layers;
    };
    net.trunk_ = load_stack("trunk");
    net.confidence_ = load_stack("confidence");
    net.logit_ = Linear::from_weights(file, prefix + ".logit");
    expected.push_back(prefix + ".logit.weight");
    expected.push_back(prefix + ".logit.bias");

    const auto check_chain = [&](const std::vector<Linear>& layers, const std::string& part, Eigen::Index input,
                                 std::string input_from) {
      for (std::size_t i = 0; i < layers.size(); ++i) {
        const std::string name = prefix + "." + part + "." + std::to_string(i) + ".weight";
        if (layers[i].in_features() != input) {
          throw format_error(file.name() + ": tensor '" + name + "' shape: expected [" + std::to_string(layers[i].out_features()) +
                             ", " + std::to_string(input) + "] (its input is the " + std::to_string(input) + " outputs of " +
                             input_from + "), found [" + std::to_string(layers[i].out_features()) + ", " +
                             std::to_string(layers[i].in_features()) + "]");
        }
        input = layers[i].out_features();
        input_from = "'" + prefix + "." + part + "." + std::to_string(i) + "'";
      }
    };
    check_chain(net.trunk_, "trunk", net.trunk_.front().in_features(), "the input");
    const Eigen::Index features = net.trunk_.back().out_features();
    const std::string trunk_last = "'" + prefix + ".trunk." + std::to_string(net.trunk_.size() - 1) + "'";
    if (net.logit_.out_features() != 1 || net.logit_.in_features() != features) {
      throw format_error(file.name() + ": tensor '" + prefix + ".logit.weight' shape: expected [1, " + std::to_string(features) +
                         "] (one logit from the " + std::to_string(features) + " outputs of " + trunk_last + "), found [" +
                         std::to_string(net.logit_.out_features()) + ", " + std::to_string(net.logit_.in_features()) + "]");
    }
    check_chain(net.confidence_, "confidence", features, trunk_last);
    if (net.confidence_.back().out_features() != 1) {
      const std::string name = prefix + ".confidence." + std::to_string(net.confidence_.size() - 1) + ".weight";
      throw format_error(file.name() + ": tensor '" + name + "' shape: expected [1, " +
                         std::to_string(net.confidence_.back().in_features()) + "] (the last confidence layer has one output), found [" +
                         std::to_string(net.confidence_.back().out_features()) + ", " +
                         std::to_string(net.confidence_.back().in_features()) + "]");
    }

    // A tensor under the prefix that no layer uses means the file and this
    // code disagree (a gap in the numbering, an unfolded batch norm, ...).
    for (const Tensor& t : file.tensors()) {
      if (t.name.compare(0, prefix.size() + 1, prefix + ".") != 0) continue;
      if (std::find(expected.begin(), expected.end(), t.name) == expected.end()) {
        throw format_error(file.name() + ": tensor '" + t.name + "': expected only " + prefix +
                           ".{trunk,confidence}.<i>.{weight,bias} numbered from 0 without gaps and " + prefix +
                           ".logit.{weight,bias} (batch norm folded), found this unused tensor");
      }
    }
    return net;
  }

  const std::string& prefix() const { return prefix_; }
  /// C, the channel count the input must have.
  Eigen::Index input_channels() const { return trunk_.front().in_features(); }
  /// H_dim, the width of the trunk's output features.
  Eigen::Index feature_channels() const { return trunk_.back().out_features(); }
  const std::vector<Linear>& trunk() const { return trunk_; }
  const Linear& logit() const { return logit_; }
  const std::vector<Linear>& confidence_head() const { return confidence_; }

  /// Runs the network on X (C x N*K, column i*K + k = candidate k of point i).
  /// The softmax sees logit_scale * logits (a sharpening the training may
  /// use, e.g. the file's `fine_logit_scale`); `logits` are returned unscaled.
  /// The points are run in blocks of kBlockPoints, on `threads` OpenMP
  /// threads; every point's output is the same for any thread count.
  /// invalid_argument when the channel count is wrong, K < 1, the column
  /// count is not a positive multiple of K, X has NaN/Inf, the scale is not
  /// finite and > 0, or threads < 1.
  CorrespondenceOutput forward(const Eigen::MatrixXf& input, Eigen::Index k, float logit_scale = 1.0f,
                               int threads = 1) const {
    const std::string who = "CorrespondenceNet '" + prefix_ + "'";
    if (input.rows() != input_channels()) {
      throw invalid_argument(who + ": input has " + std::to_string(input.rows()) + " channels, the network expects " +
                             std::to_string(input_channels()));
    }
    if (k < 1 || input.cols() < k || input.cols() % k != 0) {
      throw invalid_argument(who + ": input has " + std::to_string(input.cols()) +
                             " columns, expected a positive multiple of K=" + std::to_string(k));
    }
    // NaN would otherwise vanish in ReLU's max(); x * 0 is NaN exactly for
    // NaN and Inf, and one vectorised sum finds it (cheaper than allFinite).
    if (std::isnan((input.array() * 0.0f).sum())) throw invalid_argument(who + ": input contains NaN or Inf");
    if (!(logit_scale > 0.0f) || !std::isfinite(logit_scale)) {
      throw invalid_argument(who + ": logit scale must be finite and > 0, got " + std::to_string(logit_scale));
    }
    if (threads < 1) throw invalid_argument(who + ": threads must be >= 1, got " + std::to_string(threads));
    const Eigen::Index n = input.cols() / k;
    CorrespondenceOutput out;
    out.logits.resize(k, n);
    out.weights.resize(k, n);
    out.confidence.resize(n);
    const Eigen::Index blocks = (n + kBlockPoints - 1) / kBlockPoints;
    parallel_for(threads, blocks, [&](Eigen::Index b) {
      const Eigen::Index first = b * kBlockPoints, count = std::min(kBlockPoints, n - first);
      forward_block(input.middleCols(first * k, count * k), k, logit_scale, out, first);
    });
    return out;
  }

 private:
  /// Points per block, the threads' unit of work: a block's activations
  /// (64 x 1024 floats at K = 8) also stay in the core's cache.
  static constexpr Eigen::Index kBlockPoints = 128;

  /// forward() on the points [first, first + columns / k) of the output.
  template <class Input>
  void forward_block(const Eigen::MatrixBase<Input>& input, Eigen::Index k, float logit_scale, CorrespondenceOutput& out,
                     Eigen::Index first) const {
    const Eigen::Index n = input.cols() / k;
    // Trunk: ping-pong between two buffers local to this call.
    Eigen::MatrixXf features, scratch;
    trunk_.front().forward_into(input, features);
    relu_inplace(features);
    for (std::size_t i = 1; i < trunk_.size(); ++i) {
      trunk_[i].forward_into(features, scratch);
      relu_inplace(scratch);
      features.swap(scratch);
    }

    const Eigen::RowVectorXf logit_row = (logit_.weight() * features).array() + logit_.bias()[0];
    const Eigen::Map<const Eigen::MatrixXf> logits(logit_row.data(), k, n);  // column i*K+k -> (k, i)
    const Eigen::MatrixXf weights = softmax_columns(logit_scale == 1.0f ? Eigen::MatrixXf(logits)
                                                                        : Eigen::MatrixXf(logit_scale * logits));
    out.logits.middleCols(first, n) = logits;
    out.weights.middleCols(first, n) = weights;

    // fused_i = sum_k w_ik H_ik: the columns of candidate k are every K-th
    // column of H, a strided view.
    const Eigen::Index h = features.rows();
    Eigen::MatrixXf fused = Eigen::MatrixXf::Zero(h, n);
    for (Eigen::Index c = 0; c < k; ++c) {
      const Eigen::Map<const Eigen::MatrixXf, 0, Eigen::OuterStride<>> candidate(features.data() + c * h, h, n,
                                                                                Eigen::OuterStride<>(k * h));
      fused.noalias() += candidate * weights.row(c).asDiagonal();
    }

    Eigen::MatrixXf hidden = fused;
    for (std::size_t i = 0; i < confidence_.size(); ++i) {
      confidence_[i].forward_into(hidden, scratch);
      if (i + 1 < confidence_.size()) relu_inplace(scratch);
      hidden.swap(scratch);
    }
    out.confidence.segment(first, n) = sigmoid(hidden.array()).matrix().transpose();
  }

  std::string prefix_;
  std::vector<Linear> trunk_;
  Linear logit_;
  std::vector<Linear> confidence_;
};

}  // namespace eadreg
