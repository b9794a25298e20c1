#include "common/version.h"

namespace granrheo::common {

const char* version() { return GRANRHEO_VERSION; }

}  // namespace granrheo::common
