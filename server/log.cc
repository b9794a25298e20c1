#include "server/log.h"

#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/stdout_color_sinks.h>

#include "common/text.h"

namespace granrheo::server {

namespace {

// The %* flag: the message with control characters escaped (common::escape_text), so text a
// client or worker sent can neither end a log line early nor forge the next one.
class EscapedMessage final : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg& message, const std::tm&,
              spdlog::memory_buf_t& destination) override {
    const std::string escaped =
        common::escape_text(std::string_view(message.payload.data(), message.payload.size()));
    destination.append(escaped.data(), escaped.data() + escaped.size());
  }
  std::unique_ptr<custom_flag_formatter> clone() const override {
    return std::make_unique<EscapedMessage>();
  }
};

}  // namespace

spdlog::logger& server_log() {
  static const std::shared_ptr<spdlog::logger> logger = [] {
    std::shared_ptr<spdlog::logger> chosen = spdlog::get("granrheo-server");
    if (!chosen) chosen = spdlog::stderr_color_mt("granrheo-server");
    // spdlog's default pattern, with the escaped message in place of %v.
    auto formatter = std::make_unique<spdlog::pattern_formatter>();
    formatter->add_flag<EscapedMessage>('*').set_pattern("[%Y-%m-%d %H:%M:%S.%e] [%n] [%^%l%$] %*");
    chosen->set_formatter(std::move(formatter));
    return chosen;
  }();
  return *logger;
}

}  // namespace granrheo::server
