// libFuzzer target: KITTI .bin parser, plus write/read round trip of what it accepts.
#include <cstddef>
#include <cstdint>

#include "eadreg/io/kitti_bin.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace eadreg::io;
  const char* bytes = reinterpret_cast<const char*>(data);
  for (NonFinite policy : {NonFinite::reject, NonFinite::drop}) {
    try {
      const Scan scan = parse_kitti_bin(bytes, size, "fuzz.bin", policy);
      check_scan(scan);
      EADREG_FUZZ_CHECK(static_cast<std::size_t>(scan.xyz.cols()) + scan.dropped_non_finite == size / 16);
      const std::string again = encode_kitti_bin(scan.xyz, &scan.intensity);
      const Scan back = parse_kitti_bin(again.data(), again.size(), "round trip");
      EADREG_FUZZ_CHECK(back.xyz == scan.xyz && back.intensity == scan.intensity);
    } catch (const eadreg::error&) {
    }
  }
  return 0;
}
