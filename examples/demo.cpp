// eadreg demo: registers a simulated HDL-64E pair end to end with the shipped
// model and prints T_target_source and its error against the exact ground
// truth. Usage: example_demo [MODEL] [SEED]  (default: models/eadreg.eadw, 7)
// Exit status 0 when the registration succeeds (status ok, RTE < 2 m, RRE < 5°).
#include <cstdio>
#include <exception>
#include <string>

#include <eadreg/eadreg.hpp>
#include <eadreg/sim/simulator.hpp>

int main(int argc, char** argv) {
  try {
    const std::string model_path = argc > 1 ? argv[1] : EADREG_DEMO_MODEL;
    eadreg::sim::SimConfig config;
    config.seed = argc > 2 ? std::stoull(argv[2]) : 7;
    config.style = eadreg::sim::SceneStyle::suburban;
    std::printf("simulating an HDL-64E pair (seed %llu, frames 0 and 10)...\n",
                static_cast<unsigned long long>(config.seed));
    const eadreg::sim::ScanPair pair = eadreg::sim::make_pair(config, 0, 10);
    std::printf("source %ld points, target %ld points; model %s\n", static_cast<long>(pair.source.xyz.cols()),
                static_cast<long>(pair.target.xyz.cols()), model_path.c_str());

    const auto model = eadreg::Model::load(model_path);
    const eadreg::RegistrationResult r = eadreg::align(pair.source.xyz, pair.target.xyz, {model});
    const eadreg::PairMetrics error = eadreg::evaluate_pair(r.T_target_source, pair.T_target_source);

    std::printf("status: %s%s%s\n", eadreg::to_string(r.status), r.message.empty() ? "" : " - ", r.message.c_str());
    std::printf("T_target_source (estimated):\n");
    for (int i = 0; i < 4; ++i) {
      std::printf("  % .6f % .6f % .6f % .4f\n", r.T_target_source(i, 0), r.T_target_source(i, 1),
                  r.T_target_source(i, 2), r.T_target_source(i, 3));
    }
    std::printf("ground truth translation: % .4f % .4f % .4f\n", pair.T_target_source(0, 3), pair.T_target_source(1, 3),
                pair.T_target_source(2, 3));
    std::printf("error: RTE %.4f m, RRE %.4f deg (%s); time %.1f ms:", error.rte_m, error.rre_deg,
                error.success ? "success" : "failure", r.total_ms);
    for (const auto& s : r.stage_times) std::printf(" %s %.1f", s.stage.c_str(), s.ms);
    std::printf("\n");
    return r.ok() && error.success ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "demo: %s\n", e.what());
    return 1;
  }
}
