// eadreg odometry example: what a SLAM frontend does with the library.
// Each scan is described once; scan k is registered to scan k-1 with the
// last relative motion as the prior (the global stages run only when the
// refinement from the prior fails the final check); a failed frame is a gap.
// Usage: example_odometry [MODEL] [SEED] [FRAMES]  (default: models/eadreg.eadw, 7001, 20)
#include <cstdio>
#include <exception>
#include <optional>
#include <string>

#include <eadreg/eadreg.hpp>
#include <eadreg/sim/simulator.hpp>

int main(int argc, char** argv) {
  try {
    eadreg::retain_freed_memory();  // scan after scan: reuse the work buffers' pages (core/memory.hpp)
    const auto model = eadreg::Model::load(argc > 1 ? argv[1] : EADREG_DEMO_MODEL);
    eadreg::sim::SimConfig config;
    config.seed = argc > 2 ? std::stoull(argv[2]) : 7001;
    const int frames = argc > 3 ? std::stoi(argv[3]) : 20;
    eadreg::sim::Simulator sim(config);
    // FPFH or the learned backbone, as the model says; settings for consecutive scans.
    const eadreg::ModelPipeline pipeline(model, eadreg::presets::odometry());

    eadreg::Frame previous = pipeline.describe_frame(sim.scan(0).xyz);
    eadreg::Transform T_world_previous = eadreg::Transform::Identity();  // sensor 0 = world
    std::optional<eadreg::Transform> velocity;                           // T_{k-1,k} of the last step
    for (int k = 1; k < frames; ++k) {
      eadreg::Frame current = pipeline.describe_frame(sim.scan(k).xyz);
      const eadreg::RegistrationResult r = velocity ? pipeline.register_frames(current, previous, *velocity)
                                                    : pipeline.register_frames(current, previous);
      if (!r.ok()) {  // a gap: keep registering to the last good scan, without a prior
        std::printf("frame %d: %s (%s), no pose\n", k, eadreg::to_string(r.status), r.message.c_str());
        velocity.reset();
        continue;
      }
      velocity = r.T_target_source;
      T_world_previous = T_world_previous * r.T_target_source;
      previous = std::move(current);
      // r.information weights this edge in a pose graph (order: rotation, translation).
      const eadreg::Transform truth = sim.T_target_source(k, 0);
      std::printf("frame %d: %s path, %.1f ms, position error %.3f m\n", k, eadreg::to_string(r.path), r.total_ms,
                  (T_world_previous.topRightCorner<3, 1>() - truth.topRightCorner<3, 1>()).norm());
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "example_odometry: %s\n", e.what());
    return 1;
  }
}
