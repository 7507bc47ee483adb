#pragma once
// A simulated indoor scene walked through with a handheld sensor, as the
// indoor tests of several files simulate it.
#include <cstdint>

#include <eadreg/sim/simulator.hpp>

namespace eadreg_test {

inline eadreg::sim::SimConfig indoor_handheld(std::uint64_t seed, eadreg::sim::SensorKind sensor) {
  eadreg::sim::SimConfig config;
  config.seed = seed;
  config.style = eadreg::sim::SceneStyle::indoor;
  config.trajectory = eadreg::sim::TrajectoryKind::handheld;
  config.sensor = sensor;
  return config;
}

}  // namespace eadreg_test
