// DDIM scheduler: schedule values against their closed forms, timestep
// spacing, the epsilon identity and the update (Algorithm 1, lines 9-10).
#include <catch2/catch.hpp>

#include <cmath>
#include <random>
#include <vector>

#include <eadreg/diffusion/ddim.hpp>

namespace {

double cosine_f(double t, double T) {
  const double s = 0.008;
  const double c = std::cos((t / T + s) / (1.0 + s) * std::acos(-1.0) / 2.0);
  return c * c;
}

Eigen::MatrixXf random_matrix(Eigen::Index rows, Eigen::Index cols, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-2.0f, 2.0f);
  Eigen::MatrixXf m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

}  // namespace

TEST_CASE("ddim: cosine schedule matches the closed form", "[ddim]") {
  const int T = 1000;
  const eadreg::DdimScheduler ddim(T, eadreg::NoiseSchedule::cosine);
  CHECK(ddim.training_steps() == T);
  CHECK(ddim.alpha_bar(-1) == 1.0);
  // Without clipping, alpha_bar_t = f(t+1) / f(0) (0-based t).
  for (int t : {0, 1, 10, 100, 250, 500, 750, 900, 990}) {
    INFO("t = " << t);
    CHECK(ddim.alpha_bar(t) == Approx(cosine_f(t + 1.0, T) / cosine_f(0.0, T)).epsilon(1e-9));
    CHECK(ddim.beta(t) == Approx(1.0 - cosine_f(t + 1.0, T) / cosine_f(t, T)).epsilon(1e-9));
    CHECK(ddim.alpha(t) == Approx(1.0 - ddim.beta(t)));
  }
  // Near t = T the unclipped beta tends to 1; it is clipped at 0.999.
  CHECK(ddim.beta(T - 1) == 0.999);
  CHECK(ddim.alpha_bar(T - 1) < 1e-6);
  for (int t = 1; t < T; ++t) REQUIRE(ddim.alpha_bar(t) < ddim.alpha_bar(t - 1));
}

TEST_CASE("ddim: linear schedule matches the closed form", "[ddim]") {
  const int T = 1000;
  const eadreg::DdimScheduler ddim(T, eadreg::NoiseSchedule::linear);
  CHECK(ddim.beta(0) == Approx(1e-4));
  CHECK(ddim.beta(T - 1) == Approx(0.02));
  CHECK(ddim.beta(500) == Approx(1e-4 + (0.02 - 1e-4) * 500.0 / 999.0));
  // log alpha_bar_t = sum_s log(1 - beta_s), with beta_s in closed form.
  for (int t : {0, 10, 333, 999}) {
    double log_ab = 0.0;
    for (int s = 0; s <= t; ++s) log_ab += std::log(1.0 - (1e-4 + (0.02 - 1e-4) * s / 999.0));
    CHECK(ddim.alpha_bar(t) == Approx(std::exp(log_ab)).epsilon(1e-9));
  }
  CHECK(ddim.alpha_bar(T - 1) == Approx(4.04e-5).epsilon(0.01));  // the well-known DDPM value
}

TEST_CASE("ddim: schedule names and argument checks", "[ddim]") {
  CHECK(eadreg::noise_schedule_from_string("cosine") == eadreg::NoiseSchedule::cosine);
  CHECK(eadreg::noise_schedule_from_string("linear") == eadreg::NoiseSchedule::linear);
  CHECK_THROWS_WITH(eadreg::noise_schedule_from_string("quadratic"), Catch::Contains("quadratic"));
  CHECK_THROWS_AS(eadreg::DdimScheduler(0), eadreg::invalid_argument);
  const eadreg::DdimScheduler ddim(100);
  CHECK_THROWS_AS(ddim.alpha_bar(100), eadreg::invalid_argument);
  CHECK_THROWS_AS(ddim.alpha_bar(-2), eadreg::invalid_argument);
  CHECK_THROWS_AS(ddim.beta(-1), eadreg::invalid_argument);
  CHECK_THROWS_AS(ddim.sigma(10, 10, 0.0), eadreg::invalid_argument);
  CHECK_THROWS_AS(ddim.sigma(10, -2, 0.0), eadreg::invalid_argument);
  CHECK_THROWS_AS(ddim.sigma(10, 5, 1.5), eadreg::invalid_argument);
  CHECK_THROWS_AS(ddim.sigma(10, 5, -0.1), eadreg::invalid_argument);
  const Eigen::MatrixXf a = Eigen::MatrixXf::Ones(3, 4), b = Eigen::MatrixXf::Ones(3, 5);
  std::mt19937_64 rng(1);
  CHECK_THROWS_AS(ddim.recover_epsilon(a, b, 10), eadreg::invalid_argument);
  CHECK_THROWS_AS(ddim.recover_epsilon(a, a, -1), eadreg::invalid_argument);  // no noise at t = -1
  CHECK_THROWS_AS(ddim.step(a, b, 10, 5, 0.0, rng), eadreg::invalid_argument);
  Eigen::MatrixXf nan = a;
  nan(1, 1) = std::nanf("");
  CHECK_THROWS_AS(ddim.step(nan, a, 10, 5, 0.0, rng), eadreg::invalid_argument);
  CHECK_THROWS_AS(ddim.add_noise(a, 100, a), eadreg::invalid_argument);
}

TEST_CASE("ddim: sampling timesteps", "[ddim]") {
  const eadreg::DdimScheduler ddim(1000);
  using V = std::vector<int>;
  const auto lin = eadreg::TimestepSpacing::linspace;
  CHECK(ddim.sampling_timesteps(3) == V{999, 666, 332});  // trailing, the default
  CHECK(ddim.sampling_timesteps(4) == V{999, 749, 499, 249});
  CHECK(ddim.sampling_timesteps(1) == V{999});
  CHECK(eadreg::DdimScheduler(10).sampling_timesteps(4) == V{9, 7, 4, 2});  // 7.5 -> 8 - 1, 2.5 -> 3 - 1
  CHECK(ddim.sampling_timesteps(3, lin) == V{999, 500, 0});
  CHECK(ddim.sampling_timesteps(1, lin) == V{999});
  CHECK(ddim.sampling_timesteps(4, lin) == V{999, 666, 333, 0});
  CHECK(ddim.sampling_timesteps(3, eadreg::TimestepSpacing::leading) == V{666, 333, 0});
  // linspace rounds halves to even: 9 * 1/2 = 4.5 -> 4, 11 * 1/2 = 5.5 -> 6.
  CHECK(eadreg::DdimScheduler(10).sampling_timesteps(3, lin) == V{9, 4, 0});
  CHECK(eadreg::DdimScheduler(12).sampling_timesteps(3, lin) == V{11, 6, 0});
  CHECK(eadreg::DdimScheduler(5).sampling_timesteps(5) == V{4, 3, 2, 1, 0});
  CHECK(eadreg::DdimScheduler(5).sampling_timesteps(5, lin) == V{4, 3, 2, 1, 0});
  CHECK_THROWS_AS(ddim.sampling_timesteps(0), eadreg::invalid_argument);
  CHECK_THROWS_AS(ddim.sampling_timesteps(1001), eadreg::invalid_argument);
  for (auto spacing : {eadreg::TimestepSpacing::linspace, eadreg::TimestepSpacing::trailing, eadreg::TimestepSpacing::leading}) {
    for (int S : {1, 2, 3, 7, 50, 1000}) {
      const V ts = ddim.sampling_timesteps(S, spacing);
      REQUIRE(ts.size() == static_cast<std::size_t>(S));
      for (std::size_t i = 0; i < ts.size(); ++i) {
        REQUIRE(ts[i] >= 0);
        REQUIRE(ts[i] < 1000);
        if (i) REQUIRE(ts[i] < ts[i - 1]);
      }
    }
  }
}

TEST_CASE("ddim: epsilon recovery inverts the forward process", "[ddim]") {
  const eadreg::DdimScheduler ddim(1000);
  const Eigen::MatrixXf x0 = random_matrix(3, 50, 1), eps = random_matrix(3, 50, 2);
  for (int t : {0, 100, 500, 999}) {
    const Eigen::MatrixXf x_t = ddim.add_noise(x0, t, eps);
    const double ab = ddim.alpha_bar(t);
    CHECK(x_t(1, 7) == Approx(std::sqrt(ab) * x0(1, 7) + std::sqrt(1 - ab) * eps(1, 7)).margin(1e-5));
    // At t = 0 the division by sqrt(1 - ab) ~ 6e-3 amplifies float rounding.
    CHECK(ddim.recover_epsilon(x_t, x0, t).isApprox(eps, t == 0 ? 1e-3f : 1e-5f));
  }
}

TEST_CASE("ddim: the eta = 0 step is deterministic and exact for an exact x0", "[ddim]") {
  const eadreg::DdimScheduler ddim(1000);
  const Eigen::MatrixXf x0 = random_matrix(3, 40, 3), eps = random_matrix(3, 40, 4);
  std::mt19937_64 rng_a(1), rng_b(99);
  const Eigen::MatrixXf x_t = ddim.add_noise(x0, 500, eps);
  const Eigen::MatrixXf a = ddim.step(x_t, x0, 500, 250, 0.0, rng_a);
  const Eigen::MatrixXf b = ddim.step(x_t, x0, 500, 250, 0.0, rng_b);
  CHECK(a == b);
  CHECK(rng_a() == std::mt19937_64(1)());  // no random numbers consumed
  // With the exact x0 the step lands on the same trajectory at t_prev.
  CHECK(a.isApprox(ddim.add_noise(x0, 250, eps), 1e-5f));
  // To t_prev = -1 it returns x0 itself.
  CHECK(ddim.step(x_t, x0, 500, -1, 0.0, rng_a).isApprox(x0, 1e-5f));
  CHECK(ddim.sigma(500, 250, 0.0) == 0.0);
}

TEST_CASE("ddim: a perfect denoiser recovers x0 through the whole schedule", "[ddim]") {
  for (auto schedule : {eadreg::NoiseSchedule::cosine, eadreg::NoiseSchedule::linear}) {
    const eadreg::DdimScheduler ddim(1000, schedule);
    const Eigen::MatrixXf x0 = random_matrix(3, 64, 5);
    std::mt19937_64 rng(7);
    Eigen::MatrixXf x = eadreg::DdimScheduler::standard_normal(3, 64, rng);  // Algorithm 1 line 1
    const std::vector<int> ts = ddim.sampling_timesteps(3);
    for (std::size_t i = 0; i < ts.size(); ++i) {
      const int t_prev = i + 1 < ts.size() ? ts[i + 1] : -1;
      x = ddim.step(x, x0, ts[i], t_prev, 0.0, rng);
    }
    CHECK(x.isApprox(x0, 1e-5f));
  }
}

TEST_CASE("ddim: sigma and the stochastic step follow the DDIM formula", "[ddim]") {
  const eadreg::DdimScheduler ddim(1000);
  const int t = 600, t_prev = 300;
  const double ab_t = ddim.alpha_bar(t), ab_p = ddim.alpha_bar(t_prev);
  const double sigma1 = std::sqrt((1 - ab_p) / (1 - ab_t)) * std::sqrt(1 - ab_t / ab_p);
  CHECK(ddim.sigma(t, t_prev, 1.0) == Approx(sigma1));
  CHECK(ddim.sigma(t, t_prev, 0.5) == Approx(0.5 * sigma1));
  // eta = 1 equals DDPM's posterior std when t_prev = t - 1: sqrt(beta_t (1-ab_{t-1})/(1-ab_t)).
  CHECK(ddim.sigma(t, t - 1, 1.0) == Approx(std::sqrt(ddim.beta(t) * (1 - ddim.alpha_bar(t - 1)) / (1 - ab_t))));

  // Mean and variance of many stochastic steps from one x_t.
  const int M = 20000;
  const Eigen::MatrixXf x0 = Eigen::MatrixXf::Constant(1, M, 0.7f);
  const Eigen::MatrixXf x_t = Eigen::MatrixXf::Constant(1, M, -0.2f);
  std::mt19937_64 rng(11);
  const Eigen::MatrixXf x = ddim.step(x_t, x0, t, t_prev, 1.0, rng);
  const double eps = (-0.2 - std::sqrt(ab_t) * 0.7) / std::sqrt(1 - ab_t);
  const double mean = std::sqrt(ab_p) * 0.7 + std::sqrt(1 - ab_p - sigma1 * sigma1) * eps;
  const double sample_mean = x.cast<double>().mean();
  const double sample_var = (x.cast<double>().array() - sample_mean).square().sum() / (M - 1);
  CHECK(sample_mean == Approx(mean).margin(4 * sigma1 / std::sqrt(M)));
  CHECK(sample_var == Approx(sigma1 * sigma1).epsilon(0.05));
  // Same seed, same result.
  std::mt19937_64 rng2(11);
  CHECK(ddim.step(x_t, x0, t, t_prev, 1.0, rng2) == x);
}
