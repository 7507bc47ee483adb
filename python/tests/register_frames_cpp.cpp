// The C++ side of test_bindings.py's register_frames group: describes two
// scans with ModelPipeline::describe_frame, registers them with
// register_frames (with a guess when one is given) and prints the result as
// one JSON object, every number at full precision.
//
//   register_frames_cpp SRC TGT MODEL.eadw PRESET [16 numbers: the guess, row-major]
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include <eadreg/eadreg.hpp>
#include <eadreg/io/point_cloud_file.hpp>

namespace {

eadreg::PipelineOptions preset_options(const std::string& preset) {
  if (preset == "kitti") return eadreg::presets::kitti();
  if (preset == "odometry") return eadreg::presets::odometry();
  if (preset == "paper") return eadreg::presets::paper();
  throw eadreg::invalid_argument("unknown preset '" + preset + "'");
}

/// A JSON string: quotes and backslashes escaped, control characters (messages have none) dropped.
std::string json_string(const std::string& text) {
  std::string out = "\"";
  for (const char c : text) {
    if (c == '"' || c == '\\') out += '\\';
    if (static_cast<unsigned char>(c) >= 0x20) out += c;
  }
  return out + "\"";
}

void print_numbers(const char* key, const double* values, int count) {
  std::printf("\"%s\": [", key);
  for (int i = 0; i < count; ++i) std::printf("%s%.17g", i ? ", " : "", values[i]);
  std::printf("]");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 5 && argc != 21) {
    std::fprintf(stderr, "usage: %s SRC TGT MODEL.eadw PRESET [16 numbers of the guess, row-major]\n", argv[0]);
    return 2;
  }
  try {
    const eadreg::ModelPipeline pipeline(eadreg::Model::load(argv[3]), preset_options(argv[4]));
    const eadreg::Points3f source = eadreg::io::read_point_cloud(argv[1]).xyz;
    const eadreg::Points3f target = eadreg::io::read_point_cloud(argv[2]).xyz;
    eadreg::Frame source_frame = pipeline.describe_frame(source);
    eadreg::Frame target_frame = pipeline.describe_frame(target);
    eadreg::RegistrationResult r;
    if (argc == 21) {
      eadreg::Transform guess;
      for (int i = 0; i < 16; ++i) guess(i / 4, i % 4) = std::strtod(argv[5 + i], nullptr);
      r = pipeline.register_frames(source_frame, target_frame, guess);
    } else {
      r = pipeline.register_frames(source_frame, target_frame);
    }
    // Row-major, as numpy reads them.
    const Eigen::Matrix<double, 4, 4, Eigen::RowMajor> T = r.T_target_source;
    const Eigen::Matrix<double, 6, 6, Eigen::RowMajor> information = r.information;
    std::printf("{\"status\": \"%s\", \"path\": \"%s\", ", eadreg::to_string(r.status), eadreg::to_string(r.path));
    std::printf("\"prior_message\": %s, \"inlier_ratio\": %.17g, ", json_string(r.prior_message).c_str(), r.inlier_ratio);
    print_numbers("T_target_source", T.data(), 16);
    std::printf(", ");
    print_numbers("information", information.data(), 36);
    std::printf("}\n");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "register_frames_cpp: %s\n", e.what());
    return 1;
  }
  return 0;
}
