// A progress bar for long waits (`granrheo run`, `granrheo watch`): a bar with the percentage,
// the rate in the caller's unit and the time left, drawn on stderr so that stdout stays a
// clean table or JSON document for scripts.
//
// On a terminal the bar is redrawn in place at most ten times a second; when stderr is a file
// or a pipe (a batch job's log) it writes one plain line every few seconds at most, and only
// when the work done or the detail changed, so a log of a long wait stays short. Header-only; not
// thread-safe (one thread calls update()).
//
// Usage:
//   ProgressBar bar("shear", total_steps, "steps");
//   bar.update(done_steps);   // as often as convenient: drawing is rate-limited
//   bar.complete();           // final line at 100%; finish() keeps the last value, and the
//                             // destructor calls finish()
#pragma once

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>

namespace granrheo::client {

class ProgressBar {
 public:
  // `total` is the amount of work in `unit`s (e.g. steps, cycles, jobs); REQUIRES total > 0.
  // An empty `unit` leaves the rate out (for work measured in fractions, not countable units).
  // `enabled` = false makes every call a no-op (e.g. for --quiet).
  ProgressBar(std::string label, double total, std::string unit, bool enabled = true)
      : label_(std::move(label)),
        unit_(std::move(unit)),
        total_(total > 0.0 ? total : 1.0),
        enabled_(enabled),
        terminal_(isatty(STDERR_FILENO) == 1),
        start_(Clock::now()),
        last_draw_(start_) {}
  ~ProgressBar() { finish(); }
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;

  // Records that `done` units (cumulative, not an increment) are finished; `detail` (e.g.
  // "cycle 2/10") is shown after the time left.
  void update(double done, const std::string& detail = "") {
    if (!enabled_ || finished_) return;
    done_ = std::clamp(done, 0.0, total_);
    detail_ = detail;
    const auto now = Clock::now();
    const double since_draw = seconds(last_draw_, now);
    if (since_draw < (terminal_ ? kTerminalInterval : kLogInterval)) return;
    // A log line that repeats the last one (only the rate and ETA moved) says nothing new.
    if (!terminal_ && drawn_ && done_ == drawn_done_ && detail_ == drawn_detail_) return;
    last_draw_ = now;
    draw(now, false);
  }

  // Writes `text` as a line of its own on stderr; on a terminal the bar is drawn again under
  // it at the next update.
  void note(const std::string& text) {
    std::fprintf(stderr, "%s%s\n", terminal_ && drawn_ ? "\r\033[K" : "", text.c_str());
    std::fflush(stderr);
  }

  // Marks all the work done and draws the final line (for a task that ran to its end).
  void complete() {
    done_ = total_;
    finish();
  }

  // Draws the final state once (the bar at its last value and the total time) and ends the
  // line. Later update() calls are ignored.
  void finish() {
    if (!enabled_ || finished_) return;
    finished_ = true;
    draw(Clock::now(), true);
  }

  // Formats a duration as "42s", "3m07s" or "2h05m" (also used by callers for summaries).
  static std::string format_duration(double seconds_left) {
    if (!std::isfinite(seconds_left) || seconds_left < 0) return "?";
    const long total = std::lround(seconds_left);
    char text[32];
    if (total < 60) {
      std::snprintf(text, sizeof text, "%lds", total);
    } else if (total < 3600) {
      std::snprintf(text, sizeof text, "%ldm%02lds", total / 60, total % 60);
    } else {
      std::snprintf(text, sizeof text, "%ldh%02ldm", total / 3600, (total % 3600) / 60);
    }
    return text;
  }

 private:
  using Clock = std::chrono::steady_clock;
  static constexpr double kTerminalInterval = 0.1;  // seconds between redraws on a terminal
  static constexpr double kLogInterval = 5.0;       // seconds between lines in a log
  static constexpr int kBarWidth = 30;

  static double seconds(Clock::time_point from, Clock::time_point to) {
    return std::chrono::duration<double>(to - from).count();
  }

  // Rates are shown with an SI prefix so that 8.5e6 particle-steps/s reads "8.50M steps/s".
  static std::string format_rate(double rate) {
    static const char* const kPrefixes[] = {"", "k", "M", "G", "T"};
    int prefix = 0;
    while (rate >= 1000.0 && prefix < 4) {
      rate /= 1000.0;
      ++prefix;
    }
    char text[32];
    std::snprintf(text, sizeof text, "%.3g%s", rate, kPrefixes[prefix]);
    return text;
  }

  void draw(Clock::time_point now, bool final_line) {
    drawn_ = true;
    drawn_done_ = done_;
    drawn_detail_ = detail_;
    const double fraction = done_ / total_;
    const double elapsed = seconds(start_, now);
    const double rate = elapsed > 0.0 ? done_ / elapsed : 0.0;
    const std::string timing =
        final_line ? "in " + format_duration(elapsed)
                   : "ETA " + format_duration(rate > 0.0 ? (total_ - done_) / rate : NAN);
    std::string line = label_ + " " + percent(fraction);
    if (!unit_.empty()) line += " " + format_rate(rate) + " " + unit_ + "/s";
    line += " " + timing;
    if (!detail_.empty()) line += " (" + detail_ + ")";
    if (terminal_) {
      const int filled = static_cast<int>(fraction * kBarWidth);
      const std::string bar = std::string(filled, '#') + std::string(kBarWidth - filled, '.');
      // \r and the erase-line escape redraw in place; the final draw ends the line.
      std::fprintf(stderr, "\r\033[K[%s] %s%s", bar.c_str(), line.c_str(), final_line ? "\n" : "");
    } else {
      std::fprintf(stderr, "%s\n", line.c_str());
    }
    std::fflush(stderr);
  }

  static std::string percent(double fraction) {
    char text[16];
    std::snprintf(text, sizeof text, "%5.1f%%", 100.0 * fraction);
    return text;
  }

  std::string label_;
  std::string unit_;
  double total_;
  bool enabled_;
  bool terminal_;
  bool finished_ = false;
  double done_ = 0.0;
  std::string detail_;
  // What the last line showed.
  bool drawn_ = false;
  double drawn_done_ = 0.0;
  std::string drawn_detail_;
  Clock::time_point start_;
  Clock::time_point last_draw_;
};

}  // namespace granrheo::client
