// libFuzzer target: HRegNet pair-list parser, plus write/read round trip
// (the writer must reproduce every accepted transform bit for bit).
#include <cstddef>
#include <cstdint>

#include "eadreg/io/kitti_dataset.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace eadreg::io;
  try {
    const std::vector<FramePair> pairs = parse_pair_list(reinterpret_cast<const char*>(data), size, "fuzz pairs");
    EADREG_FUZZ_CHECK(!pairs.empty());
    const std::string again = encode_pair_list(pairs);
    const std::vector<FramePair> back = parse_pair_list(again.data(), again.size(), "round trip");
    EADREG_FUZZ_CHECK(back.size() == pairs.size());
    for (std::size_t i = 0; i < pairs.size(); ++i) {
      EADREG_FUZZ_CHECK(back[i].source == pairs[i].source && back[i].target == pairs[i].target);
      EADREG_FUZZ_CHECK(back[i].T_target_source == pairs[i].T_target_source);
    }
  } catch (const eadreg::error&) {
  }
  return 0;
}
