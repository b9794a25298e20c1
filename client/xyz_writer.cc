#include "client/xyz_writer.h"

#include <algorithm>
#include <cstdio>
#include <stdexcept>

namespace granrheo::client {

XyzWriter::XyzWriter(const std::string& path) : path_(path), out_(path) {
  if (!out_) throw std::runtime_error("cannot open trajectory file '" + path + "' for writing");
}

void XyzWriter::write_frame(const engine::Packing& packing, double time, double strain, int cycle) {
  const double length = packing.box_length;
  const double largest = packing.diameter.empty()
                             ? 0.0
                             : *std::max_element(packing.diameter.begin(), packing.diameter.end());
  char line[512];
  std::snprintf(line, sizeof line,
                "%d\nLattice=\"%.17g 0 0 %.17g %.17g 0 0 0 1\" "
                "Properties=species:S:1:pos:R:3:radius:R:1:velo:R:3:spin:R:1 pbc=\"T T F\" "
                "Time=%.17g Strain=%.17g Cycle=%d\n",
                packing.size(), length, strain * length, length, time, strain, cycle);
  out_ << line;
  for (int i = 0; i < packing.size(); ++i) {
    std::snprintf(line, sizeof line, "%s %.17g %.17g 0 %.17g %.17g %.17g 0 %.17g\n",
                  packing.diameter[i] == largest ? "L" : "S", packing.x[i], packing.y[i],
                  packing.diameter[i] / 2, packing.vx[i], packing.vy[i], packing.spin[i]);
    out_ << line;
  }
  out_.flush();
  if (!out_) throw std::runtime_error("writing trajectory file '" + path_ + "' failed");
}

}  // namespace granrheo::client
