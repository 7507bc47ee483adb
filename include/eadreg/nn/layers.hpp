#pragma once
// Inference building blocks of the CBR (1x1 Convolution, Batch norm, ReLU)
// networks F_c and F_f: a 1x1 convolution over per-candidate columns is one
// Eigen matrix product, batch norm is folded into it, and the softmax over
// the K candidates of each source point (eq. 6, 13), the sigmoid of the
// confidence head (eq. 8) and the sinusoidal time embedding of the denoiser.
//
// Layout (docs/architecture.md): a per-candidate tensor is C x (N*K),
// column i*K + k is candidate k of source point i.
#include <Eigen/Core>

#include <cmath>
#include <string>
#include <utility>

#include "eadreg/core/error.hpp"
#include "eadreg/nn/weights_file.hpp"

namespace eadreg {

/// A 1x1 convolution (a per-column affine map): y = W x + b for every column.
/// W is out x in, b has `out` entries.
class Linear {
 public:
  Linear() = default;
  Linear(Eigen::MatrixXf weight, Eigen::VectorXf bias) : weight_(std::move(weight)), bias_(std::move(bias)) {
    if (weight_.rows() < 1 || weight_.cols() < 1) throw invalid_argument("Linear: weight must be at least 1x1");
    if (bias_.size() != weight_.rows()) {
      throw invalid_argument("Linear: bias has " + std::to_string(bias_.size()) + " entries, weight has " +
                             std::to_string(weight_.rows()) + " output rows");
    }
    if (!weight_.allFinite() || !bias_.allFinite()) throw invalid_argument("Linear: weight or bias has NaN or Inf");
  }

  /// Reads `<prefix>.weight` (rank 2, out x in) and `<prefix>.bias` (rank 1,
  /// out) from a weights file; format_error when missing or mis-shaped.
  static Linear from_weights(const WeightsFile& file, const std::string& prefix) {
    Eigen::MatrixXf weight = file.matrix(prefix + ".weight");
    Eigen::VectorXf bias = file.vector(prefix + ".bias");
    if (bias.size() != weight.rows()) {
      throw format_error(file.name() + ": tensor '" + prefix + ".bias' shape: expected [" + std::to_string(weight.rows()) +
                         "] (the output rows of '" + prefix + ".weight'), found [" + std::to_string(bias.size()) + "]");
    }
    return Linear(std::move(weight), std::move(bias));
  }

  Eigen::Index in_features() const { return weight_.cols(); }
  Eigen::Index out_features() const { return weight_.rows(); }
  const Eigen::MatrixXf& weight() const { return weight_; }
  const Eigen::VectorXf& bias() const { return bias_; }

  /// out x M result of W X + b; invalid_argument when X has the wrong row count.
  Eigen::MatrixXf forward(const Eigen::MatrixXf& input) const {
    Eigen::MatrixXf output;
    forward_into(input, output);
    return output;
  }
  /// As forward(), writing into `output` (resized; reuses its storage);
  /// `input` may be a block of columns of a larger matrix.
  template <class Input>
  void forward_into(const Eigen::MatrixBase<Input>& input, Eigen::MatrixXf& output) const {
    if (input.rows() != in_features()) {
      throw invalid_argument("Linear: input has " + std::to_string(input.rows()) + " channels, layer expects " +
                             std::to_string(in_features()));
    }
    // The bias first, then the product added to it: `=` would zero the
    // output before the product and take another pass for the bias.
    output.resize(out_features(), input.cols());
    output.colwise() = bias_;
    output.noalias() += weight_ * input;
  }

 private:
  Eigen::MatrixXf weight_;
  Eigen::VectorXf bias_;
};

/// Folds inference batch norm y = gamma (z - mean) / sqrt(var + eps) + beta,
/// applied to z = W x + b, into one layer: W' = diag(s) W, b' = s (b - mean) + beta
/// with s = gamma / sqrt(var + eps).
inline Linear fold_batch_norm(const Eigen::MatrixXf& weight, const Eigen::VectorXf& bias, const Eigen::VectorXf& gamma,
                              const Eigen::VectorXf& beta, const Eigen::VectorXf& running_mean,
                              const Eigen::VectorXf& running_var, float eps = 1e-5f) {
  const Eigen::Index out = weight.rows();
  if (bias.size() != out || gamma.size() != out || beta.size() != out || running_mean.size() != out ||
      running_var.size() != out) {
    throw invalid_argument("fold_batch_norm: bias, gamma, beta, mean and var must all have " + std::to_string(out) +
                           " entries (the weight's output rows)");
  }
  if (!(eps >= 0.0f) || !std::isfinite(eps)) throw invalid_argument("fold_batch_norm: eps must be finite and >= 0");
  if (!(running_var.array() + eps > 0.0f).all()) {
    throw invalid_argument("fold_batch_norm: running_var + eps must be > 0 in every channel");
  }
  const Eigen::ArrayXf scale = gamma.array() / (running_var.array() + eps).sqrt();
  Eigen::MatrixXf folded_weight = scale.matrix().asDiagonal() * weight;
  Eigen::VectorXf folded_bias = (scale * (bias.array() - running_mean.array()) + beta.array()).matrix();
  return Linear(std::move(folded_weight), std::move(folded_bias));
}

/// max(x, 0) elementwise, in place.
template <typename Derived>
void relu_inplace(Eigen::MatrixBase<Derived>& x) {
  x = x.cwiseMax(typename Derived::Scalar(0));
}

/// 1 / (1 + exp(-x)) elementwise, written so that large |x| neither
/// overflows nor loses the small tail.
inline Eigen::ArrayXXf sigmoid(const Eigen::ArrayXXf& x) {
  return (x >= 0.0f).select(1.0f / (1.0f + (-x).exp()), x.exp() / (1.0f + x.exp()));
}
inline float sigmoid(float x) {
  return x >= 0.0f ? 1.0f / (1.0f + std::exp(-x)) : std::exp(x) / (1.0f + std::exp(x));
}

/// Softmax of every column of a K x N matrix (one column = the K candidates
/// of one source point), with the column maximum subtracted first so that
/// large logits do not overflow.
inline Eigen::MatrixXf softmax_columns(const Eigen::MatrixXf& logits) {
  if (logits.rows() < 1) throw invalid_argument("softmax_columns: need at least one row (K >= 1)");
  if (!logits.allFinite()) throw invalid_argument("softmax_columns: logits contain NaN or Inf");
  Eigen::MatrixXf result = logits.rowwise() - logits.colwise().maxCoeff();
  result = result.array().exp().matrix();
  result.array().rowwise() /= result.colwise().sum().array();
  return result;
}

/// Softmax over K of a 1 x (N*K) row grouped by consecutive K (column
/// i*K + k), returned as K x N (column i holds point i's K weights, i.e. the
/// same memory order as the input row).
inline Eigen::MatrixXf softmax_over_candidates(const Eigen::RowVectorXf& logits, Eigen::Index k) {
  if (k < 1 || logits.size() < k || logits.size() % k != 0) {
    throw invalid_argument("softmax_over_candidates: length " + std::to_string(logits.size()) +
                           " is not a positive multiple of K=" + std::to_string(k));
  }
  return softmax_columns(Eigen::Map<const Eigen::MatrixXf>(logits.data(), k, logits.size() / k));
}

/// Sinusoidal embedding of a diffusion timestep t, dimension E (even, >= 2):
/// entry j < E/2 is sin(t f_j), entry E/2 + j is cos(t f_j), with
/// f_j = exp(-ln(10000) j / (E/2)). Computed in double and rounded to float,
/// which training/ replicates in numpy float64.
inline Eigen::VectorXf sinusoidal_time_embedding(double t, Eigen::Index dim) {
  if (dim < 2 || dim % 2 != 0) throw invalid_argument("sinusoidal_time_embedding: dimension must be even and >= 2, got " + std::to_string(dim));
  if (!std::isfinite(t)) throw invalid_argument("sinusoidal_time_embedding: t must be finite");
  const Eigen::Index half = dim / 2;
  Eigen::VectorXf embedding(dim);
  for (Eigen::Index j = 0; j < half; ++j) {
    const double frequency = std::exp(-std::log(10000.0) * static_cast<double>(j) / static_cast<double>(half));
    embedding[j] = static_cast<float>(std::sin(t * frequency));
    embedding[half + j] = static_cast<float>(std::cos(t * frequency));
  }
  return embedding;
}

}  // namespace eadreg
