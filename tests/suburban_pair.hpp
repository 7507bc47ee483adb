#pragma once
// The simulated suburban pair (seed 11, frames 5 and 10) that the pipeline
// tests of both standards register.
#include <eadreg/sim/simulator.hpp>

namespace eadreg_test {

inline const eadreg::sim::ScanPair& suburban_pair() {
  static const eadreg::sim::ScanPair pair = [] {
    eadreg::sim::SimConfig config;
    config.seed = 11;
    config.style = eadreg::sim::SceneStyle::suburban;
    return eadreg::sim::make_pair(config, 5, 10);
  }();
  return pair;
}

}  // namespace eadreg_test
