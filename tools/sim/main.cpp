// eadreg-sim: simulates one LiDAR sequence and writes it in the KITTI
// odometry layout (docs/io.md) with a pair list in HRegNet's format.
//
//   eadreg-sim --seed 7 --style suburban --sensor hdl64e --frames 200 --out data/sim --sequence 00
//
// writes data/sim/sequences/00/velodyne/NNNNNN.bin, data/sim/sequences/00/calib.txt,
// data/sim/poses/00.txt and data/sim/pairs/00.txt (pairs (i, i + gap) for each --gap).
#include <cerrno>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include "eadreg/sim/kitti_writer.hpp"

namespace {

constexpr const char* kUsage =
    "usage: eadreg-sim --seed N --style urban|suburban|rural|parking|indoor\n"
    "                  --sensor hdl64e|vlp32c|vlp16|os1_128 --frames N --out DIR\n"
    "                  [--trajectory vehicle|handheld] [--sequence SS] [--gap N]...\n"
    "                  [--min-speed V] [--max-speed V]  (m/s: driving 0-15, default 5-13;\n"
    "                                                    handheld: walking 0-3, default 0.8-1.6)\n"
    "                  [--motion-distortion] [--no-noise] [--labels] [--quiet]\n"
    "Writes DIR/sequences/SS/velodyne/*.bin, DIR/sequences/SS/calib.txt, DIR/poses/SS.txt\n"
    "and DIR/pairs/SS.txt (every pair (i, i+gap), default gap 10). --labels also writes\n"
    "DIR/sequences/SS/labels/*.label (uint32 per point: eadreg::sim::PointLabel).\n";

struct Args {
  eadreg::sim::SimConfig config;
  long frames = -1;
  std::string out;
  std::string sequence = "00";
  std::vector<int> gaps;
  bool labels = false;
  bool quiet = false;
  bool seed_given = false, style_given = false, sensor_given = false;
  double min_speed = -1.0, max_speed = -1.0;  // < 0: the trajectory's default
};

[[noreturn]] void fail(const std::string& message) {
  std::cerr << "eadreg-sim: " << message << "\n" << kUsage;
  std::exit(2);
}

long parse_integer(const std::string& flag, const std::string& text, long lo, long hi) {
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(text.c_str(), &end, 10);
  if (text.empty() || *end != '\0' || errno != 0 || v < lo || v > hi) {
    fail(flag + " expects an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], found '" + text + "'");
  }
  return static_cast<long>(v);
}

double parse_number(const std::string& flag, const std::string& text) {
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || errno != 0) fail(flag + " expects a number, found '" + text + "'");
  return v;
}

Args parse(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    const auto value = [&]() -> std::string {
      if (i + 1 >= argc) fail(flag + " needs a value");
      return argv[++i];
    };
    try {
      if (flag == "--help" || flag == "-h") {
        std::cout << kUsage;
        std::exit(0);
      } else if (flag == "--seed") {
        const std::string v = value();
        errno = 0;
        char* end = nullptr;
        const unsigned long long s = std::strtoull(v.c_str(), &end, 10);
        if (v.empty() || v[0] == '-' || *end != '\0' || errno != 0) fail("--seed expects a non-negative integer, found '" + v + "'");
        a.config.seed = s;
        a.seed_given = true;
      } else if (flag == "--style") {
        a.config.style = eadreg::sim::parse_style(value());
        a.style_given = true;
      } else if (flag == "--sensor") {
        a.config.sensor = eadreg::sim::parse_sensor(value());
        a.sensor_given = true;
      } else if (flag == "--frames") {
        a.frames = parse_integer(flag, value(), 1, eadreg::sim::Simulator::kMaxFrames);
      } else if (flag == "--out") {
        a.out = value();
      } else if (flag == "--sequence") {
        a.sequence = value();
        if (a.sequence.empty() || a.sequence.find_first_not_of("0123456789") != std::string::npos) {
          fail("--sequence expects digits such as 00, found '" + a.sequence + "'");
        }
      } else if (flag == "--gap") {
        a.gaps.push_back(static_cast<int>(parse_integer(flag, value(), 1, 1000)));
      } else if (flag == "--trajectory") {
        a.config.trajectory = eadreg::sim::parse_trajectory(value());
      } else if (flag == "--min-speed") {
        a.min_speed = parse_number(flag, value());
        if (!(a.min_speed >= 0.0)) fail("--min-speed must be >= 0");
      } else if (flag == "--max-speed") {
        a.max_speed = parse_number(flag, value());
        if (!(a.max_speed >= 0.0)) fail("--max-speed must be >= 0");
      } else if (flag == "--motion-distortion") {
        a.config.motion_distortion = true;
      } else if (flag == "--no-noise") {
        a.config.noise = false;
      } else if (flag == "--labels") {
        a.labels = true;
      } else if (flag == "--quiet") {
        a.quiet = true;
      } else {
        fail("unknown argument '" + flag + "'");
      }
    } catch (const eadreg::error& e) {
      fail(e.what());
    }
  }
  if (!a.seed_given) fail("--seed is required");
  if (!a.style_given) fail("--style is required");
  if (!a.sensor_given) fail("--sensor is required");
  if (a.frames < 0) fail("--frames is required");
  if (a.out.empty()) fail("--out is required");
  if (a.gaps.empty()) a.gaps.push_back(10);
  // --min-speed / --max-speed set the speeds of the chosen trajectory.
  const bool walk = a.config.trajectory == eadreg::sim::TrajectoryKind::handheld;
  double& lo = walk ? a.config.min_walk_speed : a.config.min_speed;
  double& hi = walk ? a.config.max_walk_speed : a.config.max_speed;
  if (a.min_speed >= 0.0) lo = a.min_speed;
  if (a.max_speed >= 0.0) hi = a.max_speed;
  try {
    eadreg::sim::validate_config(a.config);
  } catch (const eadreg::error& e) {
    fail(e.what());
  }
  return a;
}

}  // namespace

int main(int argc, char** argv) {
  const Args a = parse(argc, argv);
  eadreg::sim::SequenceOptions options;
  options.sequence = a.sequence;
  options.frames = static_cast<int>(a.frames);
  options.gaps = a.gaps;
  options.labels = a.labels;
  if (!a.quiet) {
    options.progress = [&](int done, int total, std::size_t points) {
      if (done % 10 == 1 || done == total) {
        std::cerr << "eadreg-sim: sequence " << a.sequence << " frame " << done << "/" << total << " (" << points
                  << " points)\n";
      }
    };
  }
  try {
    const std::size_t pairs = eadreg::sim::write_sequence(a.config, a.out, options);
    if (!a.quiet) std::cerr << "eadreg-sim: wrote " << a.frames << " scans and " << pairs << " pairs to " << a.out << "\n";
  } catch (const std::exception& e) {
    std::cerr << "eadreg-sim: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
