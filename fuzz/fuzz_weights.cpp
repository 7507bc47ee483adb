// libFuzzer target: the weights-file parser (nn/weights_file.hpp). The file
// carries its size and a CRC-32, which random mutations almost never keep
// consistent; when the first input byte is odd the target repairs both
// before parsing so that the fuzzer reaches the entry and tensor tables.
// Whatever parses must serialise and parse again.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "eadreg/nn/weights_file.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace wf = eadreg::weights_format;
  if (size == 0) return 0;
  std::vector<unsigned char> file(data + 1, data + size);
  if ((data[0] & 1) != 0 && file.size() >= wf::min_file_size) {
    const std::uint64_t n = file.size();
    for (int b = 0; b < 8; ++b) file[wf::offsets::file_size + b] = static_cast<unsigned char>(n >> (8 * b));
    const std::size_t payload_end = file.size() - wf::checksum_size;
    const std::uint32_t crc = wf::crc32(file.data(), payload_end);
    for (int b = 0; b < 4; ++b) file[payload_end + b] = static_cast<unsigned char>(crc >> (8 * b));
  }
  eadreg::WeightsFile model;
  try {
    model = eadreg::WeightsFile::parse(file.data(), file.size(), "fuzz weights");
  } catch (const eadreg::error&) {
    return 0;
  }
  // A file that parsed must survive a round trip; any exception here aborts.
  const std::vector<unsigned char> again = model.serialize();
  const eadreg::WeightsFile back = eadreg::WeightsFile::parse(again.data(), again.size(), "round trip");
  EADREG_FUZZ_CHECK(back.serialize() == again);
  return 0;
}
