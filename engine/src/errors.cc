#include "granrheo/engine/errors.h"

namespace granrheo::engine {

const char* to_string(ErrorCode code) {
  switch (code) {
    case ErrorCode::kInvalidParams:
      return "invalid_params";
    case ErrorCode::kDiverged:
      return "diverged";
    case ErrorCode::kPreparationFailed:
      return "preparation_failed";
    case ErrorCode::kBadPacking:
      return "bad_packing";
    case ErrorCode::kBadCheckpoint:
      return "bad_checkpoint";
  }
  return "unknown";
}

}  // namespace granrheo::engine
