// LAMMPS data files (packing.h): bit-exact round trips, the optional tilt line and Velocities
// section, and a clear EngineError(kBadPacking) naming the line for each kind of bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <sstream>
#include <string>

#include "granrheo/engine/errors.h"
#include "granrheo/engine/packing.h"

namespace granrheo::engine {
namespace {

// A bidisperse packing with awkward values (no short decimal form) in every field.
Packing random_packing(int n, uint64_t seed) {
  std::mt19937_64 generator(seed);
  auto uniform = [&] { return (generator() >> 11) * 0x1.0p-53; };
  Packing packing;
  packing.box_length = 26.108937234907113;
  for (int i = 0; i < n; ++i) {
    packing.x.push_back(uniform() * packing.box_length);
    packing.y.push_back(uniform() * packing.box_length);
    packing.vx.push_back((uniform() - 0.5) * 1e-5);
    packing.vy.push_back((uniform() - 0.5) * 1e-5);
    packing.spin.push_back((uniform() - 0.5) * 1e-4);
    packing.diameter.push_back(i % 2 == 0 ? 1.0 : 1.0 / 1.4);
  }
  return packing;
}

void expect_identical(const Packing& a, const Packing& b) {
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.box_length, b.box_length);
  for (int i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a.x[i], b.x[i]) << "x of particle " << i;
    EXPECT_EQ(a.y[i], b.y[i]) << "y of particle " << i;
    EXPECT_EQ(a.vx[i], b.vx[i]) << "vx of particle " << i;
    EXPECT_EQ(a.vy[i], b.vy[i]) << "vy of particle " << i;
    EXPECT_EQ(a.spin[i], b.spin[i]) << "spin of particle " << i;
    EXPECT_EQ(a.diameter[i], b.diameter[i]) << "diameter of particle " << i;
  }
}

Packing read(const std::string& text) {
  std::istringstream in(text);
  return read_lammps_data(in);
}

// Expects the file to be refused with kBadPacking and a message containing `fragment`.
void expect_refused(const std::string& text, const std::string& fragment) {
  try {
    read(text);
    ADD_FAILURE() << "accepted a bad file; expected an error containing '" << fragment << "'";
  } catch (const EngineError& error) {
    EXPECT_EQ(error.code(), ErrorCode::kBadPacking);
    EXPECT_NE(std::string(error.what()).find(fragment), std::string::npos)
        << "message: " << error.what() << "\nexpected to contain: " << fragment;
  }
}

const std::string kHeader =
    "LAMMPS data file via write_data, version 29 Sep 2021, timestep = 0\n\n"
    "3 atoms\n1 atom types\n\n"
    "0 4 xlo xhi\n0 4 ylo yhi\n-0.5 0.5 zlo zhi\n";
const std::string kAtoms =
    "\nAtoms # sphere\n\n"
    "1 1 1 1.2732395447351628 0.5 0.5 0 0 0 0\n"
    "2 1 0.7142857142857143 1.2732395447351628 1.5 2.5 0 0 0 0\n"
    "3 1 1 1.2732395447351628 3.0 1.0 0 0 0 0\n";

TEST(LammpsData, RoundTripIsBitExact) {
  const Packing original = random_packing(200, 7);
  std::ostringstream out;
  write_lammps_data(out, original);
  const Packing reread = read(out.str());
  expect_identical(original, reread);
  // Writing the re-read packing gives the same bytes.
  std::ostringstream again;
  write_lammps_data(again, reread);
  EXPECT_EQ(out.str(), again.str());
}

TEST(LammpsData, WrittenFileHasTheLayoutLammpsReads) {
  std::ostringstream out;
  write_lammps_data(out, random_packing(4, 1));
  const std::string text = out.str();
  for (const char* line :
       {"\n4 atoms\n", "\n1 atom types\n", " xlo xhi\n", " ylo yhi\n", "-0.5 0.5 zlo zhi\n",
        "\n0 0 0 xy xz yz\n", "\nAtoms # sphere\n", "\nVelocities\n"}) {
    EXPECT_NE(text.find(line), std::string::npos) << "missing: " << line;
  }
}

TEST(LammpsData, ReadsWithoutTiltLineOrVelocities) {
  const Packing packing = read(kHeader + kAtoms);
  ASSERT_EQ(packing.size(), 3);
  EXPECT_EQ(packing.box_length, 4.0);
  EXPECT_EQ(packing.diameter[1], 0.7142857142857143);
  EXPECT_EQ(packing.x[2], 3.0);
  EXPECT_EQ(packing.y[1], 2.5);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(packing.vx[i], 0.0);
    EXPECT_EQ(packing.vy[i], 0.0);
    EXPECT_EQ(packing.spin[i], 0.0);
  }
}

TEST(LammpsData, ReadsZeroTiltVelocitiesAndUnsortedIds) {
  const std::string text = kHeader + "0 0 0 xy xz yz\n" +
                           "\nAtoms # sphere\n\n"
                           "3 1 1 1 3.0 1.0 0\n"
                           "1 1 1 1 0.5 0.5 0\n"
                           "2 1 0.5 1 1.5 2.5 0\n"
                           "\nVelocities\n\n"
                           "2 0.25 -0.5 0 0 0 0.125\n"
                           "3 0 0 0 0 0 0\n"
                           "1 1e-7 2e-7 0 0 0 -3e-7\n";
  const Packing packing = read(text);
  EXPECT_EQ(packing.x[0], 0.5);
  EXPECT_EQ(packing.diameter[1], 0.5);
  EXPECT_EQ(packing.vx[1], 0.25);
  EXPECT_EQ(packing.vy[1], -0.5);
  EXPECT_EQ(packing.spin[1], 0.125);
  EXPECT_EQ(packing.spin[0], -3e-7);
}

// Written by Debian's LAMMPS (29 Sep 2021) `write_data` after `read_data` of a granrheo file:
// its density column is m / (pi d^3 / 6), its numbers are shortest round-trip text, and
// remapping moved one x by an ulp.
const char kWrittenByLammps[] =
    R"(LAMMPS data file via write_data, version 29 Sep 2021, timestep = 0

6 atoms
1 atom types

0 6 xlo xhi
0 6 ylo yhi
-0.5 0.5 zlo zhi
0 0 0 xy xz yz

Atoms # sphere

1 1 1 1.9098593171027443 0.5 0.5 0 0 0 0
2 1 0.7142857142857143 2.6738030439438423 1.5 2.5 0 0 0 0
3 1 1 1.9098593171027443 2.5 4.5 0 0 0 0
4 1 0.7142857142857143 2.6738030439438423 3.4999999999999996 0.5 0 0 0 0
5 1 1 1.9098593171027443 4.5 2.5 0 0 0 0
6 1 0.7142857142857143 2.6738030439438423 5.5 4.5 0 0 0 0

Velocities

1 0 -0 0 0 0 0
2 0.001 -0.002 0 0 0 0.003
3 0.002 -0.004 0 0 0 0.006
4 0.003 -0.006 0 0 0 0.009000000000000001
5 0.004 -0.008 0 0 0 0.012
6 0.005 -0.01 0 0 0 0.015
)";

TEST(LammpsData, ReadsAFileLammpsWrote) {
  const Packing packing = read(kWrittenByLammps);
  ASSERT_EQ(packing.size(), 6);
  EXPECT_EQ(packing.box_length, 6.0);
  EXPECT_EQ(packing.diameter[1], 0.7142857142857143);
  EXPECT_EQ(packing.x[3], 3.4999999999999996);
  EXPECT_EQ(packing.y[2], 4.5);
  EXPECT_EQ(packing.vx[5], 0.005);
  EXPECT_EQ(packing.vy[3], -0.006);
  EXPECT_EQ(packing.spin[3], 0.009000000000000001);
}

TEST(LammpsData, ShiftsAndWrapsPositionsIntoTheBox) {
  const std::string text =
      "title\n3 atoms\n1 atom types\n-2 2 xlo xhi\n-2 2 ylo yhi\n-0.5 0.5 zlo zhi\n"
      "\nAtoms # sphere\n\n"
      "1 1 1 1 -2 -2 0\n"
      "2 1 1 1 2.5 -3 0\n"
      "3 1 1 1 0 1.999 0\n";
  const Packing packing = read(text);
  EXPECT_EQ(packing.x[0], 0.0);
  EXPECT_EQ(packing.y[0], 0.0);
  EXPECT_DOUBLE_EQ(packing.x[1], 0.5);
  EXPECT_DOUBLE_EQ(packing.y[1], 3.0);
  EXPECT_EQ(packing.x[2], 2.0);
  EXPECT_DOUBLE_EQ(packing.y[2], 3.999);
  for (int i = 0; i < 3; ++i) {
    EXPECT_GE(packing.x[i], 0.0);
    EXPECT_LT(packing.x[i], 4.0);
    EXPECT_GE(packing.y[i], 0.0);
    EXPECT_LT(packing.y[i], 4.0);
  }
}

TEST(LammpsData, SkipsSectionsAPackingDoesNotUse) {
  const std::string text = kHeader + "\nPair Coeffs # granular\n\n1 hooke 1 1\n" + kAtoms;
  EXPECT_EQ(read(text).size(), 3);
}

TEST(LammpsData, RefusesTilt) {
  expect_refused(kHeader + "0.1 0 0 xy xz yz\n" + kAtoms, "line 9: tilt xy = 0.1");
}

TEST(LammpsData, RefusesNonSquareBox) {
  expect_refused("t\n3 atoms\n0 4 xlo xhi\n0 5 ylo yhi\n-0.5 0.5 zlo zhi\n" + kAtoms,
                 "must be square");
}

TEST(LammpsData, RefusesMalformedFiles) {
  expect_refused("", "empty");
  expect_refused(kHeader, "no Atoms section");
  expect_refused("t\n0 4 xlo xhi\n0 4 ylo yhi\n" + kAtoms, "before the 'N atoms' header");
  expect_refused("t\n3 atoms\n" + kAtoms, "before the 'xlo xhi' and 'ylo yhi'");
  expect_refused("t\nthree atoms\n", "line 2: unknown keyword 'three atoms'");
  expect_refused("t\n3.5 atoms\n", "line 2: expected an integer for the number of atoms");
  expect_refused("t\n3\n", "line 2: expected a header line");
  expect_refused(kHeader + "\nBonds\n\n1 1 1 2\n", "line 10: unknown keyword 'Bonds'");
  expect_refused("t\n1 atoms\n", "number of atoms must be in [2,");
  expect_refused("t\n3 atoms\n4 bonds\n", "line 3: unsupported header 'bonds'");
  expect_refused("t\n3 atoms\n0 4 xlo xhi\n0 4 ylo yhi\n0 1 zlo zhi\n", "line 5: a 2D box");
  expect_refused("t\n3 atoms\n4 0 xlo xhi\n4 0 ylo yhi\n" + kAtoms, "must be > 0");
  expect_refused(kHeader + "\nAtoms # atomic\n\n1 1 0 0 0\n", "atom_style 'atomic'");
  // Row-level errors name the line and the column.
  const std::string atoms_head = kHeader + "\nAtoms # sphere\n\n";  // rows start on line 12
  expect_refused(atoms_head + "1 1 1 1 0 0\n", "line 12: expected an Atoms row");
  expect_refused(atoms_head + "1 1 1 1 zero 0 0\n", "line 12: expected a finite number for x");
  expect_refused(atoms_head + "1 1 1 1 nan 0 0\n", "line 12: expected a finite number for x");
  expect_refused(atoms_head + "1 1 -1 1 0 0 0\n", "line 12: the diameter of atom 1 must be > 0");
  expect_refused(atoms_head + "4 1 1 1 0 0 0\n", "line 12: atom id 4 outside 1..3");
  expect_refused(atoms_head + "0 1 1 1 0 0 0\n", "atom id 0 outside 1..3");
  expect_refused(atoms_head + "1 1 1 1 0 0 0\n1 1 1 1 1 1 0\n", "line 13: atom id 1 appears twice");
  expect_refused(atoms_head + "1 1 1 1 0 0 0\n2 1 1 1 1 1 0\n",
                 "Atoms section has 2 rows, expected 3");
  expect_refused(atoms_head + "1 0 1 1 0 0 0\n", "the type of atom 1 must be >= 1");
  expect_refused(atoms_head + "1 1 1 1 0 0 0 0 0 0.5\n", "expected an integer for an image flag");
  // Velocities: column count, ids, numbers, completeness.
  const std::string velocities_head =
      kHeader + kAtoms + "\nVelocities\n\n";  // rows start on line 18
  expect_refused(velocities_head + "1 0 0 0\n", "line 18: expected a Velocities row");
  expect_refused(velocities_head + "1 0 inf 0 0 0 0\n", "line 18: expected a finite number for vy");
  expect_refused(velocities_head + "1 0 0 0 0 0 0\n", "Velocities section has 1 rows, expected 3");
  expect_refused(kHeader + kAtoms + kAtoms, "a second Atoms section");
}

}  // namespace
}  // namespace granrheo::engine
