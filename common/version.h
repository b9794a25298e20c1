// The one version of a granrheo build (CMake's project VERSION): what `--version` of
// granrheo, granrheo-server and granrheo-worker prints and what the worker logs when it starts.
#pragma once

namespace granrheo::common {

// "0.1.0"
const char* version();

}  // namespace granrheo::common
