// CBR layers, softmax/sigmoid/time embedding and the correspondence network,
// each checked against values computed by hand or by a plain-loop reference.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <eadreg/nn/correspondence_net.hpp>
#include <eadreg/nn/layers.hpp>

namespace {

Eigen::MatrixXf random_matrix(Eigen::Index rows, Eigen::Index cols, std::mt19937_64& rng, float scale = 1.0f) {
  std::uniform_real_distribution<float> u(-scale, scale);
  Eigen::MatrixXf m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

void add_layer(eadreg::WeightsFile& w, const std::string& name, Eigen::Index out, Eigen::Index in, std::mt19937_64& rng) {
  w.add_matrix(name + ".weight", random_matrix(out, in, rng, 0.5f));
  w.add_vector(name + ".bias", random_matrix(out, 1, rng, 0.2f));
}

// A network with input C, trunk widths, confidence widths (last must be 1).
eadreg::WeightsFile make_net(const std::string& prefix, Eigen::Index c, const std::vector<Eigen::Index>& trunk,
                             const std::vector<Eigen::Index>& confidence, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  eadreg::WeightsFile w("test-net");
  Eigen::Index in = c;
  for (std::size_t i = 0; i < trunk.size(); ++i) {
    add_layer(w, prefix + ".trunk." + std::to_string(i), trunk[i], in, rng);
    in = trunk[i];
  }
  add_layer(w, prefix + ".logit", 1, in, rng);
  for (std::size_t i = 0; i < confidence.size(); ++i) {
    add_layer(w, prefix + ".confidence." + std::to_string(i), confidence[i], in, rng);
    in = confidence[i];
  }
  return w;
}

// Plain-loop reference of the forward pass described in correspondence_net.hpp.
struct Reference {
  std::vector<std::vector<double>> logits;   // [i][k]
  std::vector<std::vector<double>> weights;  // [i][k]
  std::vector<double> confidence;
};

std::vector<double> dense(const eadreg::WeightsFile& w, const std::string& layer, const std::vector<double>& x, bool relu) {
  const eadreg::Tensor& W = w.tensor(layer + ".weight");
  const eadreg::Tensor& b = w.tensor(layer + ".bias");
  const auto out = static_cast<std::size_t>(W.shape[0]), in = static_cast<std::size_t>(W.shape[1]);
  std::vector<double> y(out);
  for (std::size_t o = 0; o < out; ++o) {
    double s = b.values[o];
    for (std::size_t j = 0; j < in; ++j) s += static_cast<double>(W.values[o * in + j]) * x[j];
    y[o] = relu ? std::max(s, 0.0) : s;
  }
  return y;
}

Reference reference_forward(const eadreg::WeightsFile& w, const std::string& prefix, const Eigen::MatrixXf& X, int K,
                            std::size_t trunk_layers, std::size_t conf_layers, double scale = 1.0) {
  const int N = static_cast<int>(X.cols()) / K;
  Reference r;
  for (int i = 0; i < N; ++i) {
    std::vector<std::vector<double>> H;
    std::vector<double> logit(K), weight(K);
    for (int k = 0; k < K; ++k) {
      std::vector<double> h(static_cast<std::size_t>(X.rows()));
      for (Eigen::Index c = 0; c < X.rows(); ++c) h[static_cast<std::size_t>(c)] = X(c, i * K + k);
      for (std::size_t l = 0; l < trunk_layers; ++l) h = dense(w, prefix + ".trunk." + std::to_string(l), h, true);
      logit[k] = dense(w, prefix + ".logit", h, false)[0];
      H.push_back(h);
    }
    double mx = logit[0];
    for (double v : logit) mx = std::max(mx, v);
    double sum = 0;
    for (int k = 0; k < K; ++k) sum += weight[k] = std::exp(scale * (logit[k] - mx));
    for (double& v : weight) v /= sum;
    std::vector<double> fused(H[0].size(), 0.0);
    for (int k = 0; k < K; ++k)
      for (std::size_t c = 0; c < fused.size(); ++c) fused[c] += weight[k] * H[k][c];
    for (std::size_t l = 0; l < conf_layers; ++l) {
      fused = dense(w, prefix + ".confidence." + std::to_string(l), fused, l + 1 < conf_layers);
    }
    r.logits.push_back(logit);
    r.weights.push_back(weight);
    r.confidence.push_back(1.0 / (1.0 + std::exp(-fused[0])));
  }
  return r;
}

}  // namespace

TEST_CASE("nn: Linear is W x + b per column", "[nn]") {
  Eigen::MatrixXf W(2, 3);
  W << 1, 2, 3, -1, 0, 2;
  const Eigen::Vector2f b(0.5f, -1.0f);
  const eadreg::Linear layer(W, b);
  Eigen::MatrixXf X(3, 2);
  X << 1, 0, 2, 1, -1, 4;
  const Eigen::MatrixXf Y = layer.forward(X);
  // column 0: (1*1 + 2*2 + 3*-1 + 0.5, -1*1 + 0 + 2*-1 - 1) = (2.5, -4)
  // column 1: (0 + 2 + 12 + 0.5, 0 + 0 + 8 - 1) = (14.5, 7)
  Eigen::MatrixXf expected(2, 2);
  expected << 2.5f, 14.5f, -4.0f, 7.0f;
  CHECK(Y.isApprox(expected));
  CHECK(layer.in_features() == 3);
  CHECK(layer.out_features() == 2);
  CHECK_THROWS_AS(layer.forward(Eigen::MatrixXf::Ones(2, 4)), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::Linear(W, Eigen::Vector3f::Zero()), eadreg::invalid_argument);
  Eigen::MatrixXf bad = W;
  bad(0, 0) = std::nanf("");
  CHECK_THROWS_AS(eadreg::Linear(bad, b), eadreg::invalid_argument);
}

TEST_CASE("nn: Linear::from_weights checks the bias shape", "[nn]") {
  eadreg::WeightsFile w("layer-file");
  w.add_matrix("l.weight", Eigen::MatrixXf::Ones(4, 2));
  w.add_vector("l.bias", Eigen::VectorXf::Ones(3));
  CHECK_THROWS_WITH(eadreg::Linear::from_weights(w, "l"), Catch::Contains("'l.bias' shape: expected [4]") && Catch::Contains("found [3]"));
  CHECK_THROWS_AS(eadreg::Linear::from_weights(w, "missing"), eadreg::format_error);
}

TEST_CASE("nn: batch-norm folding matches the unfolded computation", "[nn]") {
  std::mt19937_64 rng(3);
  const Eigen::Index in = 5, out = 4, M = 7;
  const Eigen::MatrixXf W = random_matrix(out, in, rng);
  const Eigen::VectorXf b = random_matrix(out, 1, rng);
  const Eigen::VectorXf gamma = random_matrix(out, 1, rng, 2.0f);
  const Eigen::VectorXf beta = random_matrix(out, 1, rng);
  const Eigen::VectorXf mean = random_matrix(out, 1, rng);
  const Eigen::VectorXf var = random_matrix(out, 1, rng).cwiseAbs().array() + 0.1f;
  const float eps = 1e-5f;
  const Eigen::MatrixXf X = random_matrix(in, M, rng, 3.0f);
  const eadreg::Linear folded = eadreg::fold_batch_norm(W, b, gamma, beta, mean, var, eps);
  const Eigen::MatrixXf Y = folded.forward(X);
  for (Eigen::Index m = 0; m < M; ++m) {
    for (Eigen::Index o = 0; o < out; ++o) {
      double z = b[o];
      for (Eigen::Index j = 0; j < in; ++j) z += static_cast<double>(W(o, j)) * X(j, m);
      const double y = gamma[o] * (z - mean[o]) / std::sqrt(static_cast<double>(var[o]) + eps) + beta[o];
      CHECK(Y(o, m) == Approx(y).margin(1e-5));
    }
  }
  CHECK_THROWS_AS(eadreg::fold_batch_norm(W, b, gamma, beta, mean, -var, 0.0f), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::fold_batch_norm(W, b, gamma.head(3), beta, mean, var), eadreg::invalid_argument);
}

TEST_CASE("nn: ReLU and sigmoid by hand", "[nn]") {
  Eigen::MatrixXf x(1, 4);
  x << -2, 0, 0.5f, 3;
  eadreg::relu_inplace(x);
  CHECK(x(0, 0) == 0.0f);
  CHECK(x(0, 1) == 0.0f);
  CHECK(x(0, 2) == 0.5f);
  CHECK(x(0, 3) == 3.0f);

  Eigen::ArrayXXf s(1, 5);
  s << -100, -1, 0, 2, 100;
  const Eigen::ArrayXXf y = eadreg::sigmoid(s);
  CHECK(y(0, 2) == 0.5f);
  CHECK(y(0, 1) == Approx(1.0 / (1.0 + std::exp(1.0))));
  CHECK(y(0, 3) == Approx(1.0 / (1.0 + std::exp(-2.0))));
  CHECK(y(0, 4) == 1.0f);
  CHECK(y(0, 0) >= 0.0f);  // exp(-100) ~ 3.7e-44: tiny, never NaN
  CHECK(y(0, 0) < 1e-40f);
  CHECK(y.allFinite());
  CHECK(eadreg::sigmoid(-1.0f) == Approx(y(0, 1)));
}

TEST_CASE("nn: softmax over K groups consecutive columns", "[nn]") {
  Eigen::RowVectorXf logits(6);
  logits << 1, 2, 3, 0, 0, 0;  // point 0: candidates 1,2,3; point 1: all equal
  const Eigen::MatrixXf w = eadreg::softmax_over_candidates(logits, 3);
  REQUIRE(w.rows() == 3);
  REQUIRE(w.cols() == 2);
  const double z = std::exp(1.0) + std::exp(2.0) + std::exp(3.0);
  CHECK(w(0, 0) == Approx(std::exp(1.0) / z));
  CHECK(w(1, 0) == Approx(std::exp(2.0) / z));
  CHECK(w(2, 0) == Approx(std::exp(3.0) / z));
  for (int k = 0; k < 3; ++k) CHECK(w(k, 1) == Approx(1.0 / 3.0));

  // Large logits: no overflow, same answer as the shifted values.
  Eigen::RowVectorXf big(2);
  big << 1000, 1001;
  const Eigen::MatrixXf wb = eadreg::softmax_over_candidates(big, 2);
  CHECK(wb(0, 0) == Approx(1.0 / (1.0 + std::exp(1.0))));
  CHECK(wb(1, 0) == Approx(std::exp(1.0) / (1.0 + std::exp(1.0))));

  CHECK_THROWS_AS(eadreg::softmax_over_candidates(logits, 4), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::softmax_over_candidates(logits, 0), eadreg::invalid_argument);
}

TEST_CASE("nn: sinusoidal time embedding by hand", "[nn]") {
  const Eigen::VectorXf e = eadreg::sinusoidal_time_embedding(2.0, 4);
  // half = 2: f_0 = 1, f_1 = exp(-ln(10000) / 2) = 0.01
  CHECK(e[0] == Approx(std::sin(2.0)));
  CHECK(e[1] == Approx(std::sin(0.02)));
  CHECK(e[2] == Approx(std::cos(2.0)));
  CHECK(e[3] == Approx(std::cos(0.02)));
  const Eigen::VectorXf zero = eadreg::sinusoidal_time_embedding(0.0, 6);
  CHECK(zero.head(3).isZero());
  CHECK(zero.tail(3).isOnes());
  CHECK_THROWS_AS(eadreg::sinusoidal_time_embedding(1.0, 5), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::sinusoidal_time_embedding(1.0, 0), eadreg::invalid_argument);
}

TEST_CASE("nn: CorrespondenceNet matches a plain-loop reference", "[nn]") {
  const int K = 3, N = 11, C = 7;
  const eadreg::WeightsFile w = make_net("fine", C, {9, 6}, {5, 1}, 42);
  const eadreg::CorrespondenceNet net = eadreg::CorrespondenceNet::from_weights(w, "fine");
  CHECK(net.input_channels() == C);
  CHECK(net.feature_channels() == 6);
  CHECK(net.trunk().size() == 2);
  CHECK(net.confidence_head().size() == 2);
  std::mt19937_64 rng(5);
  const Eigen::MatrixXf X = random_matrix(C, N * K, rng, 2.0f);
  for (double scale : {1.0, 4.0}) {
    const eadreg::CorrespondenceOutput out = net.forward(X, K, static_cast<float>(scale));
    const Reference ref = reference_forward(w, "fine", X, K, 2, 2, scale);
    REQUIRE(out.logits.rows() == K);
    REQUIRE(out.logits.cols() == N);
    REQUIRE(out.confidence.size() == N);
    for (int i = 0; i < N; ++i) {
      for (int k = 0; k < K; ++k) {
        CHECK(out.logits(k, i) == Approx(ref.logits[i][k]).margin(1e-5));
        CHECK(out.weights(k, i) == Approx(ref.weights[i][k]).margin(1e-5));
      }
      CHECK(out.confidence[i] == Approx(ref.confidence[i]).margin(1e-5));
    }
  }
}

TEST_CASE("nn: CorrespondenceNet with a single trunk and confidence layer, by hand", "[nn]") {
  // C = 1, trunk: h = relu(x); logit = h; confidence = sigmoid(fused).
  eadreg::WeightsFile w;
  w.add_matrix("c.trunk.0.weight", Eigen::MatrixXf::Ones(1, 1));
  w.add_vector("c.trunk.0.bias", Eigen::VectorXf::Zero(1));
  w.add_matrix("c.logit.weight", Eigen::MatrixXf::Ones(1, 1));
  w.add_vector("c.logit.bias", Eigen::VectorXf::Zero(1));
  w.add_matrix("c.confidence.0.weight", Eigen::MatrixXf::Ones(1, 1));
  w.add_vector("c.confidence.0.bias", Eigen::VectorXf::Zero(1));
  const auto net = eadreg::CorrespondenceNet::from_weights(w, "c");
  Eigen::MatrixXf X(1, 4);
  X << 0, std::log(3.0f), -5, 0;  // point 0: h = (0, ln 3); point 1: h = (0, 0)
  const auto out = net.forward(X, 2);
  CHECK(out.weights(0, 0) == Approx(0.25));
  CHECK(out.weights(1, 0) == Approx(0.75));
  CHECK(out.weights(0, 1) == Approx(0.5));
  CHECK(out.logits(0, 1) == 0.0f);  // relu(-5) = 0
  CHECK(out.confidence[0] == Approx(1.0 / (1.0 + std::exp(-0.75 * std::log(3.0)))));
  CHECK(out.confidence[1] == Approx(0.5));
}

TEST_CASE("nn: CorrespondenceNet rejects files whose shapes do not fit", "[nn]") {
  std::mt19937_64 rng(1);
  const auto build = [&](const std::string& skip, const std::string& extra_name, Eigen::Index extra_out, Eigen::Index extra_in) {
    eadreg::WeightsFile w("net.eadw");
    const std::vector<std::pair<std::string, std::pair<Eigen::Index, Eigen::Index>>> layers{
        {"n.trunk.0", {8, 5}}, {"n.trunk.1", {6, 8}}, {"n.logit", {1, 6}}, {"n.confidence.0", {4, 6}}, {"n.confidence.1", {1, 4}}};
    for (const auto& [name, shape] : layers) {
      if (name == skip) continue;
      if (name == extra_name) {
        add_layer(w, name, extra_out, extra_in, rng);
      } else {
        add_layer(w, name, shape.first, shape.second, rng);
      }
    }
    return w;
  };
  CHECK_NOTHROW(eadreg::CorrespondenceNet::from_weights(build("", "", 0, 0), "n"));
  CHECK_THROWS_WITH(eadreg::CorrespondenceNet::from_weights(build("", "", 0, 0), "m"),
                    Catch::Contains("'m.trunk.0.weight'") && Catch::Contains("found no tensor"));
  CHECK_THROWS_WITH(eadreg::CorrespondenceNet::from_weights(build("", "n.trunk.1", 6, 7), "n"),
                    Catch::Contains("'n.trunk.1.weight' shape: expected [6, 8]") && Catch::Contains("found [6, 7]"));
  CHECK_THROWS_WITH(eadreg::CorrespondenceNet::from_weights(build("", "n.logit", 2, 6), "n"),
                    Catch::Contains("'n.logit.weight' shape: expected [1, 6]"));
  CHECK_THROWS_WITH(eadreg::CorrespondenceNet::from_weights(build("", "n.confidence.0", 4, 8), "n"),
                    Catch::Contains("'n.confidence.0.weight' shape: expected [4, 6]"));
  CHECK_THROWS_WITH(eadreg::CorrespondenceNet::from_weights(build("", "n.confidence.1", 2, 4), "n"),
                    Catch::Contains("'n.confidence.1.weight' shape: expected [1, 4]") && Catch::Contains("one output"));
  CHECK_THROWS_WITH(eadreg::CorrespondenceNet::from_weights(build("n.logit", "", 0, 0), "n"), Catch::Contains("'n.logit.weight'"));
  CHECK_THROWS_WITH(eadreg::CorrespondenceNet::from_weights(build("n.confidence.0", "", 0, 0), "n"),
                    Catch::Contains("'n.confidence.0.weight'"));
  // A gap in the numbering leaves trunk.2 unused: rejected, not ignored.
  {
    eadreg::WeightsFile w = build("", "", 0, 0);
    add_layer(w, "n.trunk.3", 6, 6, rng);
    CHECK_THROWS_WITH(eadreg::CorrespondenceNet::from_weights(w, "n"), Catch::Contains("'n.trunk.3.weight'") && Catch::Contains("unused"));
  }
  // An unfolded batch norm is rejected.
  {
    eadreg::WeightsFile w = build("", "", 0, 0);
    w.add_vector("n.trunk.0.running_mean", Eigen::VectorXf::Zero(8));
    CHECK_THROWS_WITH(eadreg::CorrespondenceNet::from_weights(w, "n"), Catch::Contains("running_mean"));
  }
  // Tensors of another prefix are not our business ("nx" is not under "n.").
  {
    eadreg::WeightsFile w = build("", "", 0, 0);
    w.add_vector("nx.other", Eigen::VectorXf::Zero(2));
    CHECK_NOTHROW(eadreg::CorrespondenceNet::from_weights(w, "n"));
  }
  // A weight of rank 1 is rejected.
  {
    eadreg::WeightsFile w = build("n.trunk.0", "", 0, 0);
    w.add_vector("n.trunk.0.weight", Eigen::VectorXf::Zero(8));
    w.add_vector("n.trunk.0.bias", Eigen::VectorXf::Zero(8));
    CHECK_THROWS_WITH(eadreg::CorrespondenceNet::from_weights(w, "n"), Catch::Contains("rank: expected 2"));
  }
}

TEST_CASE("nn: CorrespondenceNet rejects bad input at run time", "[nn]") {
  const eadreg::WeightsFile w = make_net("f", 4, {8}, {1}, 9);
  const auto net = eadreg::CorrespondenceNet::from_weights(w, "f");
  CHECK_THROWS_WITH(net.forward(Eigen::MatrixXf::Ones(5, 6), 3), Catch::Contains("5 channels") && Catch::Contains("expects 4"));
  CHECK_THROWS_AS(net.forward(Eigen::MatrixXf::Ones(4, 7), 3), eadreg::invalid_argument);
  CHECK_THROWS_AS(net.forward(Eigen::MatrixXf::Ones(4, 0), 3), eadreg::invalid_argument);
  CHECK_THROWS_AS(net.forward(Eigen::MatrixXf::Ones(4, 6), 0), eadreg::invalid_argument);
  CHECK_THROWS_AS(net.forward(Eigen::MatrixXf::Ones(4, 6), 3, 0.0f), eadreg::invalid_argument);
  Eigen::MatrixXf nan = Eigen::MatrixXf::Ones(4, 6);
  nan(2, 3) = std::nanf("");
  CHECK_THROWS_AS(net.forward(nan, 3), eadreg::invalid_argument);
  Eigen::MatrixXf inf = Eigen::MatrixXf::Ones(4, 6);
  inf(0, 5) = -std::numeric_limits<float>::infinity();
  CHECK_THROWS_WITH(net.forward(inf, 3), Catch::Contains("NaN or Inf"));
}

TEST_CASE("nn: CorrespondenceNet::forward on several OpenMP threads gives one thread's outputs", "[nn][parallel]") {
  const eadreg::WeightsFile w = make_net("coarse", 20, {32, 32}, {16, 1}, 12);
  const auto net = eadreg::CorrespondenceNet::from_weights(w, "coarse");
  std::mt19937_64 rng(3);
  const Eigen::MatrixXf x = random_matrix(20, 300 * 8, rng);  // blocks of 128 points, the last cut short
  const eadreg::CorrespondenceOutput one = net.forward(x, 8, 2.0f);
  const eadreg::CorrespondenceOutput several = net.forward(x, 8, 2.0f, 3);
  CHECK(one.logits == several.logits);
  CHECK(one.weights == several.weights);
  CHECK(one.confidence == several.confidence);
  // A block's outputs are its points' own: the first 100 points alone give theirs.
  const eadreg::CorrespondenceOutput head = net.forward(x.leftCols(100 * 8), 8, 2.0f);
  CHECK(head.logits.isApprox(one.logits.leftCols(100), 1e-6f));
  CHECK(head.confidence.isApprox(one.confidence.head(100), 1e-6f));
  CHECK_THROWS_WITH(net.forward(x, 8, 1.0f, 0), Catch::Contains("threads"));
}

TEST_CASE("nn: one loaded CorrespondenceNet is shared by threads", "[nn]") {
  const eadreg::WeightsFile w = make_net("coarse", 20, {32, 32}, {16, 1}, 11);
  const auto net = eadreg::CorrespondenceNet::from_weights(w, "coarse");
  std::vector<Eigen::MatrixXf> inputs;
  std::mt19937_64 rng(2);
  for (int t = 0; t < 4; ++t) inputs.push_back(random_matrix(20, 64 * 8, rng));
  std::vector<eadreg::CorrespondenceOutput> serial, parallel(4);
  for (const auto& x : inputs) serial.push_back(net.forward(x, 8));
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int rep = 0; rep < 20; ++rep) parallel[static_cast<std::size_t>(t)] = net.forward(inputs[static_cast<std::size_t>(t)], 8);
    });
  }
  for (auto& th : threads) th.join();
  for (int t = 0; t < 4; ++t) {
    CHECK(parallel[static_cast<std::size_t>(t)].logits == serial[static_cast<std::size_t>(t)].logits);
    CHECK(parallel[static_cast<std::size_t>(t)].confidence == serial[static_cast<std::size_t>(t)].confidence);
  }
}
