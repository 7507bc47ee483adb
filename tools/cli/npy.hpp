#pragma once
// Writes NumPy .npy files (format 1.0) for `eadreg dump`. Eigen's column-major
// D x N matrix has the bytes of a C-order (N, D) array, so a cloud is written
// as shape (N, 3) without copying.
#include <cstdint>
#include <string>
#include <type_traits>
#include <vector>

#include "output_file.hpp"

namespace eadreg::cli {

inline void write_npy(const std::string& path, const char* descr, const std::vector<std::size_t>& shape,
                      const void* data, std::size_t bytes) {
  std::string dict = std::string("{'descr': '") + descr + "', 'fortran_order': False, 'shape': (";
  for (std::size_t i = 0; i < shape.size(); ++i) dict += std::to_string(shape[i]) + (shape.size() == 1 || i + 1 < shape.size() ? ", " : "");
  dict += "), }";
  // Magic (6) + version (2) + length (2) + dict + newline, padded to 64 bytes.
  const std::size_t unpadded = 10 + dict.size() + 1;
  dict.append((64 - unpadded % 64) % 64, ' ');
  dict += '\n';
  const char magic[8] = {'\x93', 'N', 'U', 'M', 'P', 'Y', 1, 0};
  const auto length = static_cast<std::uint16_t>(dict.size());
  const char len_le[2] = {static_cast<char>(length & 0xff), static_cast<char>(length >> 8)};
  std::string file(magic, 8);
  file.append(len_le, 2);
  file += dict;
  file.append(static_cast<const char*>(data), bytes);
  write_output_file(path, file);
}

/// A float matrix stored column-major (rows x cols) as a C-order (cols, rows) array.
template <typename Matrix>
void write_npy_columns(const std::string& path, const Matrix& m) {
  static_assert(std::is_same_v<typename Matrix::Scalar, float>, "write_npy_columns writes float32");
  write_npy(path, "<f4", {static_cast<std::size_t>(m.cols()), static_cast<std::size_t>(m.rows())}, m.data(),
            sizeof(float) * static_cast<std::size_t>(m.size()));
}

}  // namespace eadreg::cli
