// Extended XYZ frames of a packing under shear, for OVITO (and ASE): each frame is the particle
// count, a comment line with the sheared cell and the column layout, and one row per disk:
//   Lattice="L 0 0 gamma*L L 0 0 0 1" Properties=species:S:1:pos:R:3:radius:R:1:velo:R:3:
//   spin:R:1 pbc="T T F" Time=t Strain=gamma Cycle=n
// The second cell vector (gamma L, L, 0) is the Lees-Edwards image of the box at strain gamma.
// Species "L" are the large disks (the packing's largest diameter), "S" the others; velo is
// the peculiar velocity and spin the angular velocity w_i.
#pragma once

#include <fstream>
#include <string>

#include "granrheo/engine/packing.h"

namespace granrheo::client {

class XyzWriter {
 public:
  // Opens (truncates) `path`; throws std::runtime_error naming the file when it cannot.
  explicit XyzWriter(const std::string& path);
  XyzWriter(const XyzWriter&) = delete;
  XyzWriter& operator=(const XyzWriter&) = delete;

  // Appends one frame at time t, strain gamma, during cycle `cycle` (0 before shear).
  // Throws std::runtime_error when the write fails (e.g. disk full).
  void write_frame(const engine::Packing& packing, double time, double strain, int cycle);

 private:
  std::string path_;
  std::ofstream out_;
};

}  // namespace granrheo::client
