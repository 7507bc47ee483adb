#pragma once
// DDIM scheduler (Song et al., "Denoising Diffusion Implicit Models") for the
// fine stage's correspondence diffusion (Algorithm 1, lines 1, 9 and 10).
//
// Timesteps are 0-based, t = 0 .. T-1 (the convention of the PyTorch
// training code): alpha_bar(t) = prod_{s<=t} (1 - beta_s), and t = -1 stands
// for the clean signal, alpha_bar(-1) = 1. The paper's 1-based t is ours + 1.
//
// The denoiser predicts x0 (C^_0); epsilon is recovered from it with the
// standard identity eps = (x_t - sqrt(ab_t) x0) / sqrt(1 - ab_t). The paper's
// Algorithm 1 line 9 prints (C^_0 - sqrt(ab_t) C^_t) / sqrt(1 - ab_t), which
// swaps the roles of C^_0 and C^_t; we implement the identity that follows
// from x_t = sqrt(ab_t) x0 + sqrt(1 - ab_t) eps. Line 10's alpha_{t-1} is the
// DDIM paper's cumulative alpha, our alpha_bar(t_prev). See
// docs/weights-format.md, "Diffusion conventions".
#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/transform.hpp"

namespace eadreg {

/// The beta schedule of the forward process.
enum class NoiseSchedule {
  cosine,  ///< Nichol & Dhariwal 2021, s = 0.008, beta clipped at 0.999
  linear,  ///< Ho et al. 2020, beta from 1e-4 to 0.02
};

inline const char* to_string(NoiseSchedule schedule) { return schedule == NoiseSchedule::cosine ? "cosine" : "linear"; }

/// "cosine" or "linear" (the weights file's `noise_schedule` entry).
inline NoiseSchedule noise_schedule_from_string(const std::string& name) {
  if (name == "cosine") return NoiseSchedule::cosine;
  if (name == "linear") return NoiseSchedule::linear;
  throw invalid_argument("noise schedule: expected \"cosine\" or \"linear\", found \"" + name + "\"");
}

/// How S sampling timesteps are picked from 0 .. T-1 (all descending).
enum class TimestepSpacing {
  /// The default: t_i = round(T - i T/S) - 1 (halves up), i = 0..S-1. It
  /// starts at T-1, pure noise, as Algorithm 1 line 1 draws C_T ~ N(0, 1);
  /// training/eadreg_train/ddim.py uses the same. T=1000, S=3: 999, 666, 332.
  trailing,
  /// Evenly spaced from T-1 down to 0, both included: t_i = round((S-1-i)(T-1)/(S-1)),
  /// halves to even; S = 1 gives {T-1}. T=1000, S=3: 999, 500, 0.
  linspace,
  /// t_i = (S-1-i) floor(T/S): ends at 0, e.g. T=1000, S=3: 666, 333, 0.
  leading,
};

/// Forward-process schedule plus the DDIM reverse update. Immutable after
/// construction; all methods are const and thread-safe.
class DdimScheduler {
 public:
  /// invalid_argument unless 1 <= training_steps <= 100000.
  explicit DdimScheduler(int training_steps = 1000, NoiseSchedule schedule = NoiseSchedule::cosine)
      : steps_(training_steps), schedule_(schedule) {
    if (training_steps < 1 || training_steps > 100000) {
      throw invalid_argument("DdimScheduler: training steps T must be in [1, 100000], got " + std::to_string(training_steps));
    }
    const double T = training_steps;
    betas_.resize(static_cast<std::size_t>(training_steps));
    for (int t = 0; t < training_steps; ++t) {
      if (schedule == NoiseSchedule::cosine) {
        constexpr double s = 0.008;
        const double pi = detail::kPi;
        const auto f = [&](double u) {
          const double c = std::cos((u / T + s) / (1.0 + s) * pi / 2.0);
          return c * c;
        };
        betas_[static_cast<std::size_t>(t)] = std::min(1.0 - f(t + 1.0) / f(t), 0.999);
      } else {
        betas_[static_cast<std::size_t>(t)] =
            training_steps == 1 ? 1e-4 : 1e-4 + (0.02 - 1e-4) * static_cast<double>(t) / (T - 1.0);
      }
    }
    alpha_bars_.resize(betas_.size());
    double product = 1.0;
    for (std::size_t t = 0; t < betas_.size(); ++t) {
      product *= 1.0 - betas_[t];
      alpha_bars_[t] = product;
    }
  }

  int training_steps() const { return steps_; }
  NoiseSchedule schedule() const { return schedule_; }

  /// beta_t, t in [0, T-1].
  double beta(int t) const { return betas_[index(t, "beta")]; }
  /// alpha_t = 1 - beta_t.
  double alpha(int t) const { return 1.0 - beta(t); }
  /// alpha_bar_t = prod_{s<=t} alpha_s for t in [0, T-1]; alpha_bar(-1) = 1.
  double alpha_bar(int t) const {
    if (t == -1) return 1.0;
    return alpha_bars_[index(t, "alpha_bar")];
  }

  /// S timesteps in descending order (see TimestepSpacing). Step i goes from
  /// timesteps[i] to timesteps[i+1], the last one to -1 (clean).
  std::vector<int> sampling_timesteps(int sampling_steps, TimestepSpacing spacing = TimestepSpacing::trailing) const {
    if (sampling_steps < 1 || sampling_steps > steps_) {
      throw invalid_argument("DdimScheduler: sampling steps S must be in [1, T=" + std::to_string(steps_) + "], got " +
                             std::to_string(sampling_steps));
    }
    std::vector<int> timesteps(static_cast<std::size_t>(sampling_steps));
    for (int i = 0; i < sampling_steps; ++i) {
      int t = 0;
      if (spacing == TimestepSpacing::linspace) {
        if (sampling_steps == 1) {
          t = steps_ - 1;
        } else {
          // Exact rational rounding, halves to even.
          const long long num = static_cast<long long>(sampling_steps - 1 - i) * (steps_ - 1);
          const long long den = sampling_steps - 1;
          long long q = num / den;
          const long long twice_rest = 2 * (num % den);
          if (twice_rest > den || (twice_rest == den && q % 2 == 1)) ++q;
          t = static_cast<int>(q);
        }
      } else if (spacing == TimestepSpacing::trailing) {
        const double step = static_cast<double>(steps_) / sampling_steps;
        t = static_cast<int>(std::lround(steps_ - i * step)) - 1;
      } else {
        t = (sampling_steps - 1 - i) * (steps_ / sampling_steps);
      }
      timesteps[static_cast<std::size_t>(i)] = t;
    }
    return timesteps;
  }

  /// sigma of the DDIM update from t to t_prev (DDIM eq. 16):
  /// eta sqrt((1 - ab_prev)/(1 - ab_t)) sqrt(1 - ab_t/ab_prev). eta = 0 is
  /// deterministic DDIM, eta = 1 matches DDPM's posterior variance.
  double sigma(int t, int t_prev, double eta) const {
    check_transition(t, t_prev, eta);
    const double ab_t = alpha_bar(t), ab_prev = alpha_bar(t_prev);
    return eta * std::sqrt((1.0 - ab_prev) / (1.0 - ab_t)) * std::sqrt(std::max(0.0, 1.0 - ab_t / ab_prev));
  }

  /// eps = (x_t - sqrt(ab_t) x0_hat) / sqrt(1 - ab_t) (Algorithm 1 line 9, with
  /// the standard roles; see the file comment).
  Eigen::MatrixXf recover_epsilon(const Eigen::MatrixXf& x_t, const Eigen::MatrixXf& x0_hat, int t) const {
    check_pair(x_t, x0_hat, "recover_epsilon");
    const double ab = alpha_bar(index_checked(t));
    return ((x_t.cast<double>() - std::sqrt(ab) * x0_hat.cast<double>()) / std::sqrt(1.0 - ab)).cast<float>();
  }

  /// One DDIM update (Algorithm 1 line 10):
  /// x_prev = sqrt(ab_prev) x0_hat + sqrt(1 - ab_prev - sigma^2) eps + sigma z,
  /// z ~ N(0, 1) drawn from `rng` in column-major order, only when sigma > 0
  /// (so eta = 0 consumes no random numbers). eta in [0, 1].
  Eigen::MatrixXf step(const Eigen::MatrixXf& x_t, const Eigen::MatrixXf& x0_hat, int t, int t_prev, double eta,
                       std::mt19937_64& rng) const {
    check_pair(x_t, x0_hat, "step");
    const double s = sigma(t, t_prev, eta);
    const double ab_prev = alpha_bar(t_prev);
    const Eigen::MatrixXd eps = recover_epsilon(x_t, x0_hat, t).cast<double>();
    Eigen::MatrixXd x_prev = std::sqrt(ab_prev) * x0_hat.cast<double>() + std::sqrt(std::max(0.0, 1.0 - ab_prev - s * s)) * eps;
    if (s > 0.0) x_prev += s * standard_normal(x_t.rows(), x_t.cols(), rng).cast<double>();
    return x_prev.cast<float>();
  }

  /// Forward process q(x_t | x0): sqrt(ab_t) x0 + sqrt(1 - ab_t) eps, the
  /// training side's noising (for parity tests).
  Eigen::MatrixXf add_noise(const Eigen::MatrixXf& x0, int t, const Eigen::MatrixXf& eps) const {
    check_pair(x0, eps, "add_noise");
    const double ab = alpha_bar(index_checked(t));
    return (std::sqrt(ab) * x0.cast<double>() + std::sqrt(1.0 - ab) * eps.cast<double>()).cast<float>();
  }

  /// rows x cols of N(0, 1) samples in column-major order (Algorithm 1
  /// line 1: C_T for K candidates x N points is standard_normal(K, N, rng)).
  static Eigen::MatrixXf standard_normal(Eigen::Index rows, Eigen::Index cols, std::mt19937_64& rng) {
    if (rows < 0 || cols < 0) throw invalid_argument("DdimScheduler::standard_normal: negative size");
    std::normal_distribution<float> normal(0.0f, 1.0f);
    Eigen::MatrixXf z(rows, cols);
    for (Eigen::Index i = 0; i < z.size(); ++i) z.data()[i] = normal(rng);
    return z;
  }

 private:
  std::size_t index(int t, const char* what) const {
    if (t < 0 || t >= steps_) {
      throw invalid_argument(std::string("DdimScheduler::") + what + ": timestep " + std::to_string(t) + " outside [0, " +
                             std::to_string(steps_ - 1) + "]");
    }
    return static_cast<std::size_t>(t);
  }
  int index_checked(int t) const { return static_cast<int>(index(t, "timestep")); }

  void check_transition(int t, int t_prev, double eta) const {
    index(t, "step");
    if (t_prev < -1 || t_prev >= t) {
      throw invalid_argument("DdimScheduler: previous timestep " + std::to_string(t_prev) + " must be in [-1, " +
                             std::to_string(t - 1) + "] for t=" + std::to_string(t));
    }
    if (!(eta >= 0.0 && eta <= 1.0)) throw invalid_argument("DdimScheduler: eta must be in [0, 1], got " + std::to_string(eta));
  }

  static void check_pair(const Eigen::MatrixXf& a, const Eigen::MatrixXf& b, const char* what) {
    if (a.rows() != b.rows() || a.cols() != b.cols()) {
      throw invalid_argument(std::string("DdimScheduler::") + what + ": sizes differ (" + std::to_string(a.rows()) + "x" +
                             std::to_string(a.cols()) + " vs " + std::to_string(b.rows()) + "x" + std::to_string(b.cols()) + ")");
    }
    if (a.size() == 0) throw invalid_argument(std::string("DdimScheduler::") + what + ": empty input");
    if (!a.allFinite() || !b.allFinite()) throw invalid_argument(std::string("DdimScheduler::") + what + ": input has NaN or Inf");
  }

  int steps_;
  NoiseSchedule schedule_;
  std::vector<double> betas_;
  std::vector<double> alpha_bars_;
};

}  // namespace eadreg
