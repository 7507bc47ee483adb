// Simulator throughput: scans per second per sensor and style (one thread),
// and one in-memory registration pair (two scans + a fresh scene).
#include <benchmark/benchmark.h>

#include "eadreg/sim/simulator.hpp"

namespace {

void BM_SimScan(benchmark::State& state, eadreg::sim::SensorKind sensor, eadreg::sim::SceneStyle style) {
  eadreg::sim::SimConfig cfg;
  cfg.seed = 42;
  cfg.sensor = sensor;
  cfg.style = style;
  eadreg::sim::Simulator sim(cfg);
  int frame = 0;
  std::size_t points = 0;
  for (auto _ : state) {
    const eadreg::sim::SimulatedScan scan = sim.scan(frame);
    points += scan.size();
    benchmark::DoNotOptimize(scan.xyz.data());
    frame = (frame + 1) % 600;  // a minute of driving: new tiles keep being built
  }
  state.counters["points/scan"] = benchmark::Counter(static_cast<double>(points) / static_cast<double>(state.iterations()));
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));  // items = scans
}

void BM_SimMakePair(benchmark::State& state) {
  eadreg::sim::SimConfig cfg;
  cfg.style = eadreg::sim::SceneStyle::suburban;
  std::uint64_t seed = 1;
  for (auto _ : state) {
    cfg.seed = seed++;
    const eadreg::sim::ScanPair pair = eadreg::sim::make_pair(cfg, 0, 10);
    benchmark::DoNotOptimize(pair.target.xyz.data());
  }
}

using eadreg::sim::SceneStyle;
using eadreg::sim::SensorKind;
BENCHMARK_CAPTURE(BM_SimScan, hdl64e_urban, SensorKind::hdl64e, SceneStyle::urban_canyon)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SimScan, hdl64e_suburban, SensorKind::hdl64e, SceneStyle::suburban)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SimScan, hdl64e_rural, SensorKind::hdl64e, SceneStyle::rural_road)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SimScan, hdl64e_parking, SensorKind::hdl64e, SceneStyle::parking_lot)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SimScan, vlp32c_suburban, SensorKind::vlp32c, SceneStyle::suburban)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SimScan, vlp16_suburban, SensorKind::vlp16, SceneStyle::suburban)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SimScan, os1_128_suburban, SensorKind::os1_128, SceneStyle::suburban)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SimMakePair)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
