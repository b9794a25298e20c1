// The server library's logger: spdlog on stderr (stdout belongs to the host program, e.g.
// `granrheo submit` printing a sweep id), shared by every part of granrheo_server_lib.
// Nothing logged may contain a token.
#pragma once

#include <spdlog/spdlog.h>

namespace granrheo::server {

// The "granrheo-server" logger, created on first use (thread-safe); a host program may
// register its own logger of that name first to redirect it. Either way its messages are
// written with control characters escaped (common::escape_text): one event, one line.
spdlog::logger& server_log();

}  // namespace granrheo::server
