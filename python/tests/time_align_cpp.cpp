// The C++ side of python/tests/time_align.py: one eadreg::align call on two
// scan files, timed around the call as the Python side times eadreg.align.
//   eadreg_time_align_cpp SRC TGT MODEL.eadw   ->   {"status": ..., "wall_ms": ..., "total_ms": ..., "T": [...]}
#include <chrono>
#include <cstdio>
#include <exception>

#include <eadreg/eadreg.hpp>
#include <eadreg/io/point_cloud_file.hpp>

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: eadreg_time_align_cpp SRC TGT MODEL.eadw\n");
    return 2;
  }
  try {
    const auto source = eadreg::io::read_point_cloud(argv[1]);
    const auto target = eadreg::io::read_point_cloud(argv[2]);
    const auto model = eadreg::Model::load(argv[3]);
    const auto start = std::chrono::steady_clock::now();
    const eadreg::RegistrationResult r = eadreg::align(source.xyz, target.xyz, {model, eadreg::presets::kitti()});
    const double wall_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    std::printf("{\"status\": \"%s\", \"wall_ms\": %.17g, \"total_ms\": %.17g, \"T\": [", eadreg::to_string(r.status),
                wall_ms, r.total_ms);
    for (int i = 0; i < 16; ++i) std::printf("%s%.17g", i ? ", " : "", r.T_target_source(i / 4, i % 4));
    std::printf("]}\n");
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "eadreg_time_align_cpp: %s\n", e.what());
    return 1;
  }
}
