// libFuzzer target: KITTI poses parser, and the pair transforms built from it.
#include <cstddef>
#include <cstdint>

#include "eadreg/io/kitti_dataset.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const std::vector<eadreg::Transform> poses =
        eadreg::io::parse_poses(reinterpret_cast<const char*>(data), size, "fuzz poses");
    EADREG_FUZZ_CHECK(!poses.empty());
    for (const eadreg::Transform& P : poses) {
      EADREG_FUZZ_CHECK(P.allFinite());
      EADREG_FUZZ_CHECK(P.row(3) == Eigen::RowVector4d(0, 0, 0, 1));
    }
    const eadreg::Transform T = eadreg::io::kitti_T_target_source(poses.front(), poses.front(), poses.back());
    EADREG_FUZZ_CHECK(T.allFinite());
  } catch (const eadreg::error&) {
  }
  return 0;
}
