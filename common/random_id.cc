#include "common/random_id.h"

#include <cstdint>
#include <random>

namespace granrheo::common {

std::string random_hex(size_t bytes) {
  static thread_local std::random_device device;
  static constexpr char kHex[] = "0123456789abcdef";
  std::string text;
  text.reserve(2 * bytes);
  for (size_t i = 0; i < bytes; i += 4) {
    uint32_t word = device();
    for (size_t j = 0; j < 4 && i + j < bytes; ++j, word >>= 8) {
      text += kHex[(word >> 4) & 15];
      text += kHex[word & 15];
    }
  }
  return text;
}

}  // namespace granrheo::common
