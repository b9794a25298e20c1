#include "server/log.h"

#include <spdlog/sinks/stdout_color_sinks.h>

namespace granrheo::server {

spdlog::logger& server_log() {
  static const std::shared_ptr<spdlog::logger> logger = [] {
    if (auto existing = spdlog::get("granrheo-server")) return existing;
    return spdlog::stderr_color_mt("granrheo-server");
  }();
  return *logger;
}

}  // namespace granrheo::server
