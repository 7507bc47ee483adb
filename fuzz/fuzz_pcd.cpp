// libFuzzer target: PCD parser (every encoding), plus write/read round
// trip of what it accepts.
#include <cstddef>
#include <cstdint>

#include "eadreg/io/pcd.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace eadreg::io;
  const char* bytes = reinterpret_cast<const char*>(data);
  for (NonFinite policy : {NonFinite::reject, NonFinite::drop}) {
    try {
      const Scan scan = parse_pcd(bytes, size, "fuzz.pcd", policy);
      check_scan(scan);
      const Eigen::VectorXf* intensity = scan.intensity.size() > 0 ? &scan.intensity : nullptr;
      const std::string again = encode_pcd(scan.xyz, intensity);
      const Scan back = parse_pcd(again.data(), again.size(), "round trip");
      EADREG_FUZZ_CHECK(back.xyz == scan.xyz && back.intensity == scan.intensity);
    } catch (const eadreg::error&) {
    }
  }
  return 0;
}
