// The engine's one exception type: a code a program can branch on and a message a person can
// act on (e.g. "dt too large: blew up at step 41230 (kinetic energy 3e5)").
#pragma once

#include <stdexcept>
#include <string>

namespace granrheo::engine {

enum class ErrorCode {
  kInvalidParams,      // a parameter outside its range (message names the field and range)
  kDiverged,           // NaN or blow-up during a run
  kPreparationFailed,  // relaxation did not reach T_K < threshold within its step budget
  kBadPacking,         // malformed packing file, or one that does not match the params
  kBadCheckpoint,      // checkpoint blob corrupt or from another build/format
};

const char* to_string(ErrorCode code);  // "invalid_params", "diverged", ...

class EngineError : public std::runtime_error {
 public:
  EngineError(ErrorCode code, const std::string& message)
      : std::runtime_error(message), code_(code) {}
  ErrorCode code() const { return code_; }

 private:
  ErrorCode code_;
};

}  // namespace granrheo::engine
