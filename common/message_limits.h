// The largest gRPC message granrheo-server accepts or sends, shared by the server, the worker
// and the CLI so that none of them builds a message the others refuse.
//
// A job checkpoint is 277 bytes per particle (state arrays, neighbour list, histories;
// measured at N = 1000 and 4000), so one fits under the cap up to N ~ 60 000; a worker skips
// checkpoints that would not fit (the job then runs to its end without resumable state, and says so
// in its log) rather than have every upload refused.
#pragma once

#include <cstddef>

namespace granrheo::common {

inline constexpr int kMaxMessageBytes = 16 * 1024 * 1024;
// Room left in a message for everything but its one large payload (a checkpoint's engine
// state, or a summary's trajectories): the job's parameters with up to 1000 trajectory particle
// ids (under 7 KB), ids, counters and the payload's own framing.
inline constexpr int kMessageOverheadBytes = 64 * 1024;

// Whether a payload of `bytes` fits in one message next to everything else. The server
// applies the same test to an uploaded checkpoint, so a checkpoint it stores always fits in
// the lease that hands it out again.
inline constexpr bool fits_in_a_message(double bytes) {
  return bytes <= static_cast<double>(kMaxMessageBytes - kMessageOverheadBytes);
}

// An upper bound on the encoded size of a summary's trajectories: `particles` trajectories of
// the two cycles a summary keeps, each sample three tagged doubles (27 bytes) in a tagged,
// length-prefixed entry (2 bytes), each trajectory with its particle id and framing (16 bytes).
inline constexpr double trajectory_bytes(double particles, double samples_per_cycle) {
  return particles * (16.0 + 2.0 * samples_per_cycle * 29.0);
}

}  // namespace granrheo::common
