#pragma once
// The learned detector/descriptor backbone (HRegNet's, sized
// for one CPU core; docs/detector.md): per candidate point, a local encoder
// over its k nearest dense points and a context encoder over its nearest
// candidates, then a unit descriptor and the uncertainty σ of eq. 5.
// Every size comes from the `backbone.*` tensor shapes (docs/weights-format.md).
// Inference is batched Eigen matrix products over blocks of candidates.
#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/nn/layers.hpp"
#include "eadreg/nn/weights_file.hpp"

namespace eadreg {

/// k x M neighbour table: column i lists the neighbours of candidate i.
using NeighbourTable = Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic>;

/// What the network needs besides the weights: the candidates and their
/// neighbour tables (features/learned_backbone.hpp computes them).
struct BackboneGraph {
  std::vector<std::uint32_t> candidates;  ///< indices into the dense cloud
  Points3f candidate_points;              ///< dense.col(candidates[i])
  NeighbourTable local;                   ///< k_local x M, indices into the dense cloud, nearest first
  Eigen::MatrixXf local_squared_distances;  ///< k_local x M, of `local`
  NeighbourTable context;                 ///< k_context x M, indices into the candidates
};

/// Network outputs, one column / entry per candidate.
struct BackboneOutput {
  Descriptors descriptors;  ///< D x M, unit columns
  Eigen::VectorXf sigma;    ///< M, softplus(.) + 0.001 > 0
};

class BackboneNet {
 public:
  /// Builds the network from `<prefix>.local.<i>`, `<prefix>.context.<i>`,
  /// `<prefix>.descriptor` and `<prefix>.sigma.<i>` and the hyper-parameters
  /// backbone_candidates, backbone_local_k, backbone_context_k.
  static BackboneNet from_weights(const WeightsFile& file, const std::string& prefix = "backbone") {
    BackboneNet net;
    const auto layers = [&](const std::string& group) {
      std::vector<Linear> out;
      while (file.has_tensor(prefix + "." + group + "." + std::to_string(out.size()) + ".weight")) {
        out.push_back(Linear::from_weights(file, prefix + "." + group + "." + std::to_string(out.size())));
      }
      if (out.empty()) {
        throw format_error(file.name() + ": tensor '" + prefix + "." + group + ".0.weight': expected it in the file (the backbone's " +
                           group + " layers), found no tensor of that name");
      }
      return out;
    };
    net.local_ = layers("local");
    net.context_ = layers("context");
    net.sigma_ = layers("sigma");
    net.descriptor_ = Linear::from_weights(file, prefix + ".descriptor");
    const auto chain = [&](const std::vector<Linear>& ls, const std::string& group, Eigen::Index in) {
      for (std::size_t i = 0; i < ls.size(); ++i) {
        const Eigen::Index want = i == 0 ? in : ls[i - 1].out_features();
        if (ls[i].in_features() != want) {
          throw format_error(file.name() + ": tensor '" + prefix + "." + group + "." + std::to_string(i) +
                             ".weight': expected " + std::to_string(want) + " input channels, found " +
                             std::to_string(ls[i].in_features()));
        }
      }
    };
    chain(net.local_, "local", 4);
    chain(net.context_, "context", 4 + net.local_.back().out_features());
    const Eigen::Index joint = net.local_.back().out_features() + net.context_.back().out_features();
    chain(net.sigma_, "sigma", joint);
    chain({net.descriptor_}, "descriptor", joint);
    if (net.sigma_.back().out_features() != 1) {
      throw format_error(file.name() + ": tensor '" + prefix + ".sigma." + std::to_string(net.sigma_.size() - 1) +
                         ".weight': expected 1 output (sigma), found " + std::to_string(net.sigma_.back().out_features()));
    }
    // A dangling tensor means the file and this code disagree on the architecture.
    for (const Tensor& t : file.tensors()) {
      if (t.name.rfind(prefix + ".", 0) != 0) continue;
      const std::string rest = t.name.substr(prefix.size() + 1);
      bool known = rest == "descriptor.weight" || rest == "descriptor.bias";
      for (const auto& [group, n] : {std::pair<std::string, std::size_t>{"local", net.local_.size()},
                                     {"context", net.context_.size()}, {"sigma", net.sigma_.size()}}) {
        for (std::size_t i = 0; i < n; ++i) {
          const std::string stem = group + "." + std::to_string(i) + ".";
          known = known || rest == stem + "weight" || rest == stem + "bias";
        }
      }
      if (!known) {
        throw format_error(file.name() + ": tensor '" + t.name + "': expected only the backbone's layer tensors under '" +
                           prefix + ".', found this one");
      }
    }
    const auto positive = [&](const char* key) {
      const std::int64_t v = file.get_int(key);
      if (v < 1 || v > (1 << 24)) {
        throw format_error(file.name() + ": hyper-parameter '" + key + "': expected a count >= 1, found " + std::to_string(v));
      }
      return static_cast<std::size_t>(v);
    };
    net.candidates_ = positive("backbone_candidates");
    net.local_k_ = positive("backbone_local_k");
    net.context_k_ = positive("backbone_context_k");
    return net;
  }

  std::size_t candidates() const { return candidates_; }
  std::size_t local_k() const { return local_k_; }
  std::size_t context_k() const { return context_k_; }
  Eigen::Index dimension() const { return descriptor_.out_features(); }
  Eigen::Index local_channels() const { return local_.back().out_features(); }
  Eigen::Index context_channels() const { return context_.back().out_features(); }
  /// Multiply-accumulates per cloud of `m` candidates (docs/detector.md).
  double macs(std::size_t m) const {
    double total = 0;
    for (const Linear& l : local_) total += static_cast<double>(l.in_features() * l.out_features()) * local_k_;
    total += static_cast<double>(context_[0].in_features() * context_[0].out_features());  // once per candidate
    for (std::size_t i = 1; i < context_.size(); ++i)
      total += static_cast<double>(context_[i].in_features() * context_[i].out_features()) * context_k_;
    for (const Linear& l : sigma_) total += static_cast<double>(l.in_features() * l.out_features());
    total += static_cast<double>(descriptor_.in_features() * descriptor_.out_features());
    return total * static_cast<double>(m);
  }

  /// Descriptors and σ of every candidate of `graph` over `dense`.
  BackboneOutput forward(const Points3f& dense, const BackboneGraph& graph) const {
    const Eigen::Index M = graph.candidate_points.cols();
    const auto kl = static_cast<Eigen::Index>(local_k_), kc = static_cast<Eigen::Index>(context_k_);
    if (M < 1 || static_cast<std::size_t>(M) != graph.candidates.size()) {
      throw invalid_argument("BackboneNet::forward: " + std::to_string(graph.candidates.size()) + " candidate indices for " +
                             std::to_string(M) + " candidate points");
    }
    if (graph.local.rows() != kl || graph.local.cols() != M || graph.context.rows() != kc || graph.context.cols() != M) {
      throw invalid_argument("BackboneNet::forward: neighbour tables must be " + std::to_string(kl) + " x M and " +
                             std::to_string(kc) + " x M (M = " + std::to_string(M) + ")");
    }
    if (graph.local.size() > 0 && graph.local.maxCoeff() >= static_cast<std::uint32_t>(dense.cols())) {
      throw invalid_argument("BackboneNet::forward: a local neighbour index is outside the dense cloud");
    }
    if (graph.context.maxCoeff() >= static_cast<std::uint32_t>(M)) {
      throw invalid_argument("BackboneNet::forward: a context neighbour index is outside the candidates");
    }
    const Points3f& c = graph.candidate_points;
    constexpr Eigen::Index block = 128;  // candidates per batched product: keeps the activations in cache

    // Local encoder: per neighbour [x_j - x_i, |x_j - x_i|], CBR layers, max over k.
    Eigen::MatrixXf f_local(local_channels(), M);
    Eigen::MatrixXf input(4, block * kl), a, b;
    for (Eigen::Index i0 = 0; i0 < M; i0 += block) {
      const Eigen::Index n = std::min(block, M - i0);
      input.resize(4, n * kl);
      for (Eigen::Index i = 0; i < n; ++i) {
        for (Eigen::Index k = 0; k < kl; ++k) {
          const Eigen::Vector3f d = dense.col(graph.local(k, i0 + i)) - c.col(i0 + i);
          // Fixed-size writes: the comma initializer into a dynamic block
          // drew a false -Warray-bounds from GCC 12 with AVX-512.
          input.col(i * kl + k).head<3>() = d;
          input(3, i * kl + k) = d.norm();
        }
      }
      run_layers(local_, input, a, b);
      const Eigen::MatrixXf& h = local_.size() % 2 ? a : b;
      for (Eigen::Index i = 0; i < n; ++i) f_local.col(i0 + i) = h.middleCols(i * kl, kl).rowwise().maxCoeff();
    }

    // Context encoder. Its first layer is linear in [x_j, f_local(j)] - W_x x_i
    // plus w_d |x_j - x_i|, so the per-candidate products are computed once.
    const Linear& first = context_[0];
    const Eigen::MatrixXf W_x = first.weight().leftCols(3);
    const Eigen::VectorXf w_d = first.weight().col(3);
    const Eigen::MatrixXf per_neighbour = W_x * c + first.weight().rightCols(local_channels()) * f_local;  // H x M
    const Eigen::MatrixXf per_centre = (-(W_x * c)).colwise() + first.bias();                              // H x M
    const std::vector<Linear> rest(context_.begin() + 1, context_.end());
    Eigen::MatrixXf f_context(context_channels(), M);
    Eigen::MatrixXf h0(first.out_features(), block * kc);
    for (Eigen::Index i0 = 0; i0 < M; i0 += block) {
      const Eigen::Index n = std::min(block, M - i0);
      h0.resize(first.out_features(), n * kc);
      for (Eigen::Index i = 0; i < n; ++i) {
        for (Eigen::Index k = 0; k < kc; ++k) {
          const std::uint32_t j = graph.context(k, i0 + i);
          const float dist = (c.col(j) - c.col(i0 + i)).norm();
          h0.col(i * kc + k) = (per_neighbour.col(j) + per_centre.col(i0 + i) + dist * w_d).cwiseMax(0.0f);
        }
      }
      const Eigen::MatrixXf* h = &h0;
      if (!rest.empty()) {
        run_layers(rest, h0, a, b);
        h = rest.size() % 2 ? &a : &b;
      }
      for (Eigen::Index i = 0; i < n; ++i) f_context.col(i0 + i) = h->middleCols(i * kc, kc).rowwise().maxCoeff();
    }

    Eigen::MatrixXf joint(local_channels() + context_channels(), M);
    joint.topRows(local_channels()) = f_local;
    joint.bottomRows(context_channels()) = f_context;
    BackboneOutput out;
    out.descriptors = descriptor_.forward(joint);
    for (Eigen::Index i = 0; i < M; ++i) out.descriptors.col(i) /= std::max(out.descriptors.col(i).norm(), 1e-12f);
    Eigen::MatrixXf s = joint;
    for (std::size_t l = 0; l < sigma_.size(); ++l) {
      s = sigma_[l].forward(s);
      if (l + 1 < sigma_.size()) relu_inplace(s);
    }
    out.sigma.resize(M);
    for (Eigen::Index i = 0; i < M; ++i) {
      const float x = s(0, i);  // softplus, overflow-free
      out.sigma(i) = std::max(x, 0.0f) + std::log1p(std::exp(-std::abs(x))) + 0.001f;
    }
    return out;
  }

 private:
  /// CBR layers (ReLU after each) alternating between two buffers: the
  /// result is in `a` for an odd layer count, in `b` for an even one.
  static void run_layers(const std::vector<Linear>& layers, const Eigen::MatrixXf& input, Eigen::MatrixXf& a,
                         Eigen::MatrixXf& b) {
    const Eigen::MatrixXf* in = &input;
    for (std::size_t l = 0; l < layers.size(); ++l) {
      Eigen::MatrixXf& out = l % 2 ? b : a;
      layers[l].forward_into(*in, out);
      relu_inplace(out);
      in = &out;
    }
  }

  std::vector<Linear> local_, context_, sigma_;
  Linear descriptor_;
  std::size_t candidates_ = 2048, local_k_ = 32, context_k_ = 16;
};

}  // namespace eadreg
