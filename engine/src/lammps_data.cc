// LAMMPS data files for atom_style sphere in 2D (packing.h: read_lammps_data,
// write_lammps_data).
//
// The layout is the one `write_data` produces: a title line; header lines "N atoms",
// "N atom types", "xlo xhi", "ylo yhi", "zlo zhi" and, for a triclinic box, "xy xz yz"; then
// sections, each a keyword line followed by a blank line and one row per atom. Only the Atoms
// ("id type diameter density x y z [ix iy iz]") and Velocities ("id vx vy vz wx wy wz")
// sections carry what a packing needs; other sections (e.g. the pair coefficients that
// write_data adds for some pair styles) are skipped.
//
// Velocities: a Packing holds peculiar velocities, a LAMMPS file lab velocities. They differ
// by gdot(t) y, which is zero for the packings this file format is used for: a relaxed packing
// at the start of shear, where LAMMPS's `fix deform` applies rate 0 on its first step and the
// box is at rest. So both directions copy the velocities unchanged; a file written by LAMMPS
// in the middle of a shear run would need its streaming profile removed first.
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <istream>
#include <numbers>
#include <optional>
#include <ostream>
#include <sstream>
#include <string>
#include <vector>

#include "granrheo/contract/limits.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/packing.h"

namespace granrheo::engine {
namespace {

// The density column written for a disk of diameter d. LAMMPS's read_data turns density into
// mass with the volume of a sphere, pi d^3 / 6, even in 2D (its own write_data writes
// m / (pi d^3 / 6)), so 6 / (pi d) gives m = d^2 (SPEC.md: m_i = (d_i/d0)^2 m) without a
// `set density/disc` command. Reading ignores the column: masses follow from the diameters.
double lammps_density(double diameter) { return 6.0 / (std::numbers::pi * diameter); }

// Sections LAMMPS may write for a granular packing that carry nothing a Packing needs.
const char* const kSkippedSections[] = {"Masses", "Pair Coeffs", "PairIJ Coeffs"};

[[noreturn]] void fail(int line_number, const std::string& message) {
  throw EngineError(ErrorCode::kBadPacking,
                    "LAMMPS data file, line " + std::to_string(line_number) + ": " + message);
}

// Drops a '#' comment and surrounding white space.
std::string strip(const std::string& line) {
  std::string text = line.substr(0, line.find('#'));
  const auto first = text.find_first_not_of(" \t\r");
  if (first == std::string::npos) return "";
  const auto last = text.find_last_not_of(" \t\r");
  return text.substr(first, last - first + 1);
}

std::vector<std::string> split(const std::string& text) {
  std::vector<std::string> words;
  std::istringstream stream(text);
  std::string word;
  while (stream >> word) words.push_back(word);
  return words;
}

// A finite number; `what` names it in the error ("x of atom 12").
double parse_double(const std::string& word, int line_number, const std::string& what) {
  errno = 0;
  char* end = nullptr;
  const double value = std::strtod(word.c_str(), &end);
  if (word.empty() || *end != '\0' || errno == ERANGE || !std::isfinite(value)) {
    fail(line_number, "expected a finite number for " + what + ", got '" + word + "'");
  }
  return value;
}

int64_t parse_integer(const std::string& word, int line_number, const std::string& what) {
  errno = 0;
  char* end = nullptr;
  const long long value = std::strtoll(word.c_str(), &end, 10);
  if (word.empty() || *end != '\0' || errno == ERANGE) {
    fail(line_number, "expected an integer for " + what + ", got '" + word + "'");
  }
  return value;
}

bool starts_with_number(const std::string& text) {
  const char c = text.empty() ? '\0' : text[0];
  return (c >= '0' && c <= '9') || c == '-' || c == '+' || c == '.';
}

struct Header {
  std::optional<int64_t> atoms;
  std::optional<double> xlo, xhi, ylo, yhi;
};

// One header line: numbers followed by keywords ("1000 atoms", "0 26.1 xlo xhi").
void parse_header_line(const std::vector<std::string>& words, int line_number, Header* header) {
  auto keyword_is = [&](size_t numbers, const std::string& keyword) {
    if (words.size() <= numbers) return false;
    std::string joined;
    for (size_t i = numbers; i < words.size(); ++i) joined += (i > numbers ? " " : "") + words[i];
    return joined == keyword;
  };
  if (keyword_is(1, "atoms")) {
    const int64_t atoms = parse_integer(words[0], line_number, "the number of atoms");
    if (atoms < contract::limits::kMinParticles || atoms > contract::limits::kMaxParticles) {
      fail(line_number,
           "number of atoms must be in [" + std::to_string(contract::limits::kMinParticles) + ", " +
               std::to_string(contract::limits::kMaxParticles) + "], got " + std::to_string(atoms));
    }
    header->atoms = atoms;
  } else if (keyword_is(1, "atom types")) {
    if (parse_integer(words[0], line_number, "the number of atom types") < 1) {
      fail(line_number, "number of atom types must be at least 1");
    }
  } else if (keyword_is(2, "xlo xhi")) {
    header->xlo = parse_double(words[0], line_number, "xlo");
    header->xhi = parse_double(words[1], line_number, "xhi");
  } else if (keyword_is(2, "ylo yhi")) {
    header->ylo = parse_double(words[0], line_number, "ylo");
    header->yhi = parse_double(words[1], line_number, "yhi");
  } else if (keyword_is(2, "zlo zhi")) {
    const double zlo = parse_double(words[0], line_number, "zlo");
    const double zhi = parse_double(words[1], line_number, "zhi");
    if (!(zlo < 0.0 && zhi > 0.0)) {
      fail(line_number, "a 2D box needs zlo < 0 < zhi so that z = 0 lies inside it");
    }
  } else if (keyword_is(3, "xy xz yz")) {
    const char* names[] = {"xy", "xz", "yz"};
    for (int i = 0; i < 3; ++i) {
      if (parse_double(words[i], line_number, names[i]) != 0.0) {
        fail(line_number, std::string("tilt ") + names[i] + " = " + words[i] +
                              " is not supported: a packing is an unsheared box, so xy, xz and "
                              "yz must all be 0");
      }
    }
  } else if (words.size() >= 2) {
    // Counts of things a granular packing does not have (bonds, angles, ellipsoids, ...)
    // are accepted only when zero.
    if (parse_integer(words[0], line_number, "a header count") != 0) {
      std::string keyword;
      for (size_t i = 1; i < words.size(); ++i) keyword += (i > 1 ? " " : "") + words[i];
      fail(line_number, "unsupported header '" + keyword + "': only atoms are supported");
    }
  } else {
    fail(line_number,
         "expected a header line such as 'N atoms' or 'xlo xhi', got '" + words[0] + "'");
  }
}

// Wraps a coordinate relative to the box origin into [0, L).
double wrap(double coordinate, double origin, double length) {
  double shifted = coordinate - origin;
  if (shifted >= 0.0 && shifted < length) return shifted;
  shifted -= length * std::floor(shifted / length);
  // floor can leave exactly L after rounding (a value a hair below 0).
  return shifted >= length ? 0.0 : shifted;
}

}  // namespace

Packing read_lammps_data(std::istream& in) {
  std::string line;
  int line_number = 0;
  if (!std::getline(in, line)) fail(1, "the file is empty (expected a title line)");
  line_number = 1;

  Header header;
  Packing packing;
  std::vector<char> atom_seen, velocity_seen;
  double box_length = 0.0, xlo = 0.0, ylo = 0.0;
  bool atoms_section_seen = false;

  // Everything from the first section keyword on is checked against the header, so the header
  // is validated once, when the first section starts.
  auto finish_header = [&](int at_line) {
    if (!header.atoms) fail(at_line, "section before the 'N atoms' header line");
    if (!header.xlo || !header.ylo) {
      fail(at_line, "section before the 'xlo xhi' and 'ylo yhi' header lines");
    }
    const double lx = *header.xhi - *header.xlo;
    const double ly = *header.yhi - *header.ylo;
    if (!(lx > 0.0) || !(ly > 0.0))
      fail(at_line, "box lengths xhi - xlo and yhi - ylo must be > 0");
    if (std::abs(lx - ly) > 1e-12 * lx) {
      std::ostringstream message;
      message.precision(17);
      message << "the box must be square (xhi - xlo = yhi - ylo), got " << lx << " x " << ly;
      fail(at_line, message.str());
    }
    box_length = lx;
    xlo = *header.xlo;
    ylo = *header.ylo;
    const int n = static_cast<int>(*header.atoms);
    packing.box_length = box_length;
    packing.x.assign(n, 0.0);
    packing.y.assign(n, 0.0);
    packing.vx.assign(n, 0.0);
    packing.vy.assign(n, 0.0);
    packing.spin.assign(n, 0.0);
    packing.diameter.assign(n, 0.0);
    atom_seen.assign(n, 0);
    velocity_seen.assign(n, 0);
  };

  // Reads an atom id and checks it is in 1..N and new in this section.
  auto parse_id = [&](const std::string& word, std::vector<char>& seen, const char* section) {
    const int64_t id = parse_integer(word, line_number, "the atom id");
    if (id < 1 || id > *header.atoms) {
      fail(line_number, "atom id " + word + " outside 1.." + std::to_string(*header.atoms) +
                            " (ids must be 1..N with N from the 'atoms' header line)");
    }
    if (seen[id - 1]) fail(line_number, "atom id " + word + " appears twice in " + section);
    seen[id - 1] = 1;
    return static_cast<int>(id - 1);
  };

  enum class Section { kHeader, kAtoms, kVelocities, kOther };
  Section section = Section::kHeader;
  int rows_in_section = 0;
  int section_line = 0;
  auto end_section = [&]() {
    if ((section == Section::kAtoms || section == Section::kVelocities) &&
        rows_in_section != *header.atoms) {
      fail(section_line, std::string(section == Section::kAtoms ? "Atoms" : "Velocities") +
                             " section has " + std::to_string(rows_in_section) +
                             " rows, expected " + std::to_string(*header.atoms));
    }
  };

  while (std::getline(in, line)) {
    ++line_number;
    const std::string text = strip(line);
    if (text.empty()) continue;
    const std::vector<std::string> words = split(text);
    if (!starts_with_number(text)) {
      // A section keyword.
      const bool known = text == "Atoms" || text == "Velocities" ||
                         std::find(std::begin(kSkippedSections), std::end(kSkippedSections),
                                   text) != std::end(kSkippedSections);
      if (!known) {
        fail(line_number, "unknown keyword '" + text +
                              "': expected a header line such as 'N atoms' or a section "
                              "such as 'Atoms # sphere' or 'Velocities'");
      }
      if (section == Section::kHeader) finish_header(line_number);
      end_section();
      rows_in_section = 0;
      section_line = line_number;
      if (text == "Atoms") {
        // The style comment is stripped; LAMMPS writes "Atoms # sphere".
        if (atoms_section_seen) fail(line_number, "a second Atoms section");
        const std::string style = line.find('#') == std::string::npos
                                      ? std::string("sphere")
                                      : strip(line.substr(line.find('#') + 1));
        if (style != "sphere") {
          fail(line_number, "Atoms section is for atom_style '" + style +
                                "', expected 'sphere' (id type diameter density x y z)");
        }
        atoms_section_seen = true;
        section = Section::kAtoms;
      } else if (text == "Velocities") {
        section = Section::kVelocities;
      } else {
        section = Section::kOther;
      }
      continue;
    }
    switch (section) {
      case Section::kHeader:
        parse_header_line(words, line_number, &header);
        break;
      case Section::kAtoms: {
        if (words.size() != 7 && words.size() != 10) {
          fail(line_number,
               "expected an Atoms row 'id type diameter density x y z [ix iy iz]' "
               "(7 or 10 columns), got " +
                   std::to_string(words.size()) + " columns");
        }
        const int index = parse_id(words[0], atom_seen, "the Atoms section");
        const std::string atom = "atom " + words[0];
        if (parse_integer(words[1], line_number, "the type of " + atom) < 1) {
          fail(line_number, "the type of " + atom + " must be >= 1");
        }
        const double diameter = parse_double(words[2], line_number, "the diameter of " + atom);
        if (!(diameter > 0.0)) fail(line_number, "the diameter of " + atom + " must be > 0");
        parse_double(words[3], line_number, "the density of " + atom);
        const double x = parse_double(words[4], line_number, "x of " + atom);
        const double y = parse_double(words[5], line_number, "y of " + atom);
        parse_double(words[6], line_number, "z of " + atom);
        for (size_t i = 7; i < words.size(); ++i) {
          parse_integer(words[i], line_number, "an image flag of " + atom);
        }
        packing.diameter[index] = diameter;
        packing.x[index] = wrap(x, xlo, box_length);
        packing.y[index] = wrap(y, ylo, box_length);
        ++rows_in_section;
        break;
      }
      case Section::kVelocities: {
        if (words.size() != 7) {
          fail(line_number, "expected a Velocities row 'id vx vy vz wx wy wz' (7 columns), got " +
                                std::to_string(words.size()) + " columns");
        }
        const int index = parse_id(words[0], velocity_seen, "the Velocities section");
        const std::string atom = " of atom " + words[0];
        packing.vx[index] = parse_double(words[1], line_number, "vx" + atom);
        packing.vy[index] = parse_double(words[2], line_number, "vy" + atom);
        parse_double(words[3], line_number, "vz" + atom);
        parse_double(words[4], line_number, "wx" + atom);
        parse_double(words[5], line_number, "wy" + atom);
        packing.spin[index] = parse_double(words[6], line_number, "wz" + atom);
        ++rows_in_section;
        break;
      }
      case Section::kOther:
        break;
    }
  }
  end_section();
  if (!atoms_section_seen) fail(line_number, "no Atoms section (expected a line 'Atoms # sphere')");
  return packing;
}

void write_lammps_data(std::ostream& out, const Packing& packing) {
  const int n = packing.size();
  char buffer[256];
  auto put = [&](const char* format, auto... values) {
    std::snprintf(buffer, sizeof buffer, format, values...);
    out << buffer;
  };
  out << "LAMMPS data file written by granrheo (atom_style sphere, 2D)\n\n";
  put("%d atoms\n1 atom types\n\n", n);
  put("0 %.17g xlo xhi\n", packing.box_length);
  put("0 %.17g ylo yhi\n", packing.box_length);
  out << "-0.5 0.5 zlo zhi\n";
  out << "0 0 0 xy xz yz\n\n";
  out << "Atoms # sphere\n\n";
  for (int i = 0; i < n; ++i) {
    put("%d 1 %.17g %.17g %.17g %.17g 0 0 0 0\n", i + 1, packing.diameter[i],
        lammps_density(packing.diameter[i]), packing.x[i], packing.y[i]);
  }
  out << "\nVelocities\n\n";
  for (int i = 0; i < n; ++i) {
    put("%d %.17g %.17g 0 0 0 %.17g\n", i + 1, packing.vx[i], packing.vy[i], packing.spin[i]);
  }
  if (!out) throw EngineError(ErrorCode::kBadPacking, "could not write the LAMMPS data file");
}

}  // namespace granrheo::engine
