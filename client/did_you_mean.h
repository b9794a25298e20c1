// The nearest known name to a typo: how the CLI answers an unknown command, option or sweep
// file key.
#pragma once

#include <string>
#include <vector>

namespace granrheo::client {

// "; did you mean 'X'?" for the known name nearest to `typed`, when one is near enough to be
// a typo (a third of its letters wrong at most), else "".
std::string did_you_mean(const std::string& typed, const std::vector<std::string>& known);

}  // namespace granrheo::client
