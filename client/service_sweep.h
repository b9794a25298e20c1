// The flags that describe a sweep (`granrheo submit` and `granrheo local` take the same ones)
// and their translation into the API's SweepSpec, range-checked here so that bad input is
// refused before any server is asked.
#pragma once

#include <string>
#include <vector>

#include "client/protocol_options.h"
#include "granrheo.pb.h"
#include "granrheo/contract/params.h"

namespace CLI {
class App;
class Option;
}  // namespace CLI

namespace granrheo::client {

// Parses a grid of values for `field`: a comma-separated list whose items are numbers or
// `start:stop:count` log-spaced ranges (count >= 2 values from start to stop, both > 0, each
// rounded to 12 significant digits so that 1e-4:1e-1:4 gives 0.001, not 0.0010000000000000002).
// Throws CommandError(kExitUsage) naming the field on anything else (empty items, text, NaN,
// a log range through 0).
std::vector<double> parse_grid(const std::string& field, const std::string& text);

class SweepFlags {
 public:
  // Registers the grid, protocol, preparation and bookkeeping flags on `command`, and --file
  // (a sweep file holding any of them, client/sweep_file.h). `command` must outlive this.
  void add_to(CLI::App* command);
  // The sweep the flags and the --file describe (a flag given overrides the file), every
  // protocol field set (to the engine's default where neither gives it: the server's
  // canonical form fills the same defaults). Throws CommandError(kExitUsage) naming the
  // field when the file or a grid does not parse or a job of the grid is outside the
  // engine's ranges.
  v1::SweepSpec to_spec();
  // The sweep file (YAML, or JSON) of `spec`, every flag written out (defaults too, so that the
  // file means the same sweep under a later build's defaults): `granrheo submit --file` of it
  // submits the same jobs. `comment` heads it.
  // `json`: as one JSON object, without the comment.
  static std::string to_file(const v1::SweepSpec& spec, const std::string& comment,
                             bool json = false);

 private:
  // The flags' values that give `spec`.
  void set_from(const v1::SweepSpec& spec);

  // The options a sweep file may set (every flag add_to registers but --file), in order, and
  // the grids among them.
  std::vector<CLI::Option*> sweep_options_;
  std::vector<const CLI::Option*> grid_options_;
  std::string file_;
  std::string mu_, gamma0_;
  // --omega and --phi as grids (empty: the protocol's default, like `granrheo run`'s).
  std::string omega_, phi_;
  int samples_ = 1;
  uint64_t seed_ = 1;
  std::string name_;
  int priority_ = 0;
  // The protocol, bound to the same flags as `granrheo run` (client/protocol_options.h).
  contract::Params params_;
  NamedChoices choices_;
};

}  // namespace granrheo::client
