// The one version of a granrheo build: CMake's project VERSION plus, when built from a git
// checkout, the commit ("+g" and its short hash) and ".dirty" when tracked files had
// uncommitted changes (common/build_version.cmake, rerun at every build). What `--version` of
// granrheo, granrheo-server and granrheo-worker prints, what the worker logs when it starts,
// and what it reports with each job's summary (JobSummary.build_version, the results' and
// cycles' build_version column).
#pragma once

namespace granrheo::common {

// "0.1.0+gcb86743", "0.1.0+gcb86743.dirty", or "0.1.0" built without git.
const char* version();

}  // namespace granrheo::common
