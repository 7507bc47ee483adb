// libFuzzer target: KITTI calib.txt parser.
#include <cstddef>
#include <cstdint>

#include "eadreg/io/kitti_dataset.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const eadreg::Transform Tr = eadreg::io::parse_calib(reinterpret_cast<const char*>(data), size, "fuzz calib");
    EADREG_FUZZ_CHECK(Tr.allFinite());
    EADREG_FUZZ_CHECK(Tr.row(3) == Eigen::RowVector4d(0, 0, 0, 1));
    EADREG_FUZZ_CHECK(eadreg::io::detail::rigid_problem(Tr).empty());
  } catch (const eadreg::error&) {
  }
  return 0;
}
