// Forward pass of the correspondence networks at the pipeline's sizes, on
// random weights written and read back through the weights file:
// coarse F_c (256 points x K=8) and one fine F_f step (1024 points x K=3).
#include <benchmark/benchmark.h>

#include <random>
#include <string>
#include <vector>

#include <eadreg/diffusion/ddim.hpp>
#include <eadreg/nn/correspondence_net.hpp>

namespace {

Eigen::MatrixXf random_matrix(Eigen::Index rows, Eigen::Index cols, std::mt19937_64& rng, float scale) {
  std::uniform_real_distribution<float> u(-scale, scale);
  Eigen::MatrixXf m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

// Trunk 64-64, confidence 32-1, as training/eadreg_train/model.py builds them.
void add_net(eadreg::WeightsFile& w, const std::string& prefix, Eigen::Index channels, std::mt19937_64& rng) {
  const auto layer = [&](const std::string& name, Eigen::Index out, Eigen::Index in) {
    w.add_matrix(name + ".weight", random_matrix(out, in, rng, 1.0f / std::sqrt(static_cast<float>(in))));
    w.add_vector(name + ".bias", random_matrix(out, 1, rng, 0.1f));
  };
  layer(prefix + ".trunk.0", 64, channels);
  layer(prefix + ".trunk.1", 64, 64);
  layer(prefix + ".logit", 1, 64);
  layer(prefix + ".confidence.0", 32, 64);
  layer(prefix + ".confidence.1", 1, 32);
}

eadreg::WeightsFile round_trip(const eadreg::WeightsFile& w) {
  const std::vector<unsigned char> bytes = w.serialize();
  return eadreg::WeightsFile::parse(bytes.data(), bytes.size(), "bench");
}

// Args: points N, candidates K, input channels C.
void BM_CorrespondenceNetForward(benchmark::State& state) {
  const auto n = static_cast<Eigen::Index>(state.range(0));
  const auto k = static_cast<Eigen::Index>(state.range(1));
  const auto c = static_cast<Eigen::Index>(state.range(2));
  std::mt19937_64 rng(1);
  eadreg::WeightsFile w;
  add_net(w, "net", c, rng);
  const auto net = eadreg::CorrespondenceNet::from_weights(round_trip(w), "net");
  const Eigen::MatrixXf input = random_matrix(c, n * k, rng, 1.0f);
  for (auto _ : state) {
    eadreg::CorrespondenceOutput out = net.forward(input, k);
    benchmark::DoNotOptimize(out.confidence.data());
  }
  state.SetItemsProcessed(state.iterations() * n * k);
}
BENCHMARK(BM_CorrespondenceNetForward)
    ->ArgNames({"N", "K", "C"})
    ->Args({256, 8, 80})     // coarse F_c
    ->Args({1024, 3, 80})    // one fine F_f step
    ->Args({1024, 3, 150})   // fine with D=64 descriptors: 10 + 2*64 + 2 + 1 (C_t) + 16 (time) = 157 channels
    ->Unit(benchmark::kMicrosecond);

void BM_DdimStep(benchmark::State& state) {
  const eadreg::DdimScheduler ddim(1000);
  std::mt19937_64 rng(2);
  const Eigen::MatrixXf x_t = random_matrix(3, 1024, rng, 1.0f), x0 = random_matrix(3, 1024, rng, 1.0f);
  for (auto _ : state) {
    Eigen::MatrixXf x = ddim.step(x_t, x0, 666, 332, 0.0, rng);
    benchmark::DoNotOptimize(x.data());
  }
}
BENCHMARK(BM_DdimStep)->Unit(benchmark::kMicrosecond);

void BM_WeightsParse(benchmark::State& state) {
  std::mt19937_64 rng(3);
  eadreg::WeightsFile w;
  add_net(w, "coarse", 528, rng);  // 256-d descriptors in the coarse stage
  add_net(w, "fine", 157, rng);
  const std::vector<unsigned char> bytes = w.serialize();
  for (auto _ : state) {
    eadreg::WeightsFile parsed = eadreg::WeightsFile::parse(bytes.data(), bytes.size(), "bench");
    benchmark::DoNotOptimize(parsed.tensors().data());
  }
  state.SetBytesProcessed(state.iterations() * static_cast<std::int64_t>(bytes.size()));
}
BENCHMARK(BM_WeightsParse)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
