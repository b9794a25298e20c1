// Random ids and secrets as lower-case hex: the server's sweep and lease ids, the embedded
// mode's throw-away tokens. Hex passes the id rule (common/text.h) and gRPC metadata alike.
#pragma once

#include <cstddef>
#include <string>

namespace granrheo::common {

// `bytes` bytes from std::random_device as 2 * bytes characters of 0-9 a-f.
std::string random_hex(size_t bytes);

}  // namespace granrheo::common
