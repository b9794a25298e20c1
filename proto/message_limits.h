// The largest gRPC message granrheo-server accepts or sends, shared by the server, the worker
// and the CLI so that none of them builds a message the others refuse.
//
// A job checkpoint is 277 bytes per particle (state arrays, neighbour list, histories;
// measured at N = 1000 and 4000), so one fits under the cap up to N ~ 60 000; a worker skips
// checkpoints that would not fit (the job then runs to its end without resumable state, and says so
// in its log) rather than have every upload refused.
#pragma once

namespace granrheo {

inline constexpr int kMaxMessageBytes = 16 * 1024 * 1024;
// Room left in a message for everything but a checkpoint's state bytes.
inline constexpr int kMessageOverheadBytes = 4096;

}  // namespace granrheo
