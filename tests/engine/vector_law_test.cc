// The AVX2 contact law (contact_law_avx2.h) against the scalar evaluator (contact_law.h) on
// random touching contacts, bit for bit and field by field: normal, force, torques, torque
// arms, the normal and tangential dissipative forces, the sliding loss rate, sliding or
// sticking, and the new tangential displacement; the paper's law with friction (mu = 0 to 10,
// sticking and sliding contacts, zero and non-zero histories) and without.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>

#include "engine/src/contact_law.h"
#include "engine/src/contact_law_avx2.h"

namespace granrheo::engine::detail {
namespace {

#if defined(__x86_64__)

// Four contacts, one per lane.
struct Lanes {
  double dx[4], dy[4], r2[4], dij[4], dvx[4], dvy[4], di[4], dj[4], wi[4], wj[4], ut[4];
};

// The lanes' VectorContact, stored.
struct LaneResults {
  double nx[4], ny[4], fx[4], fy[4], torque_i[4], torque_j[4], arm_i[4], arm_j[4];
  double normal_damping[4], tangential_dissipative[4], sliding_loss_rate[4], sliding[4];
  double history[4];
};

template <bool kFrictional>
__attribute__((target("avx2"))) LaneResults evaluate_vector(const ContactCoefficients& c,
                                                            const Lanes& in, double dt) {
  const VectorContact v = evaluate_contacts_avx2<kFrictional>(
      VectorCoefficients::from(c), _mm256_loadu_pd(in.dx), _mm256_loadu_pd(in.dy),
      _mm256_loadu_pd(in.r2), _mm256_loadu_pd(in.dij), _mm256_loadu_pd(in.dvx),
      _mm256_loadu_pd(in.dvy), _mm256_loadu_pd(in.di), _mm256_loadu_pd(in.dj),
      _mm256_loadu_pd(in.wi), _mm256_loadu_pd(in.wj), _mm256_loadu_pd(in.ut), _mm256_set1_pd(dt));
  LaneResults out;
  _mm256_storeu_pd(out.nx, v.nx);
  _mm256_storeu_pd(out.ny, v.ny);
  _mm256_storeu_pd(out.fx, v.fx);
  _mm256_storeu_pd(out.fy, v.fy);
  _mm256_storeu_pd(out.torque_i, v.torque_i);
  _mm256_storeu_pd(out.torque_j, v.torque_j);
  _mm256_storeu_pd(out.arm_i, v.arm_i);
  _mm256_storeu_pd(out.arm_j, v.arm_j);
  _mm256_storeu_pd(out.normal_damping, v.normal_damping);
  _mm256_storeu_pd(out.tangential_dissipative, v.tangential_dissipative);
  _mm256_storeu_pd(out.sliding_loss_rate, v.sliding_loss_rate);
  _mm256_storeu_pd(out.sliding, v.sliding);
  _mm256_storeu_pd(out.history, v.history);
  return out;
}

uint64_t bits(double value) {
  uint64_t out = 0;
  std::memcpy(&out, &value, sizeof out);
  return out;
}

// Random coefficients, shared by a group of four lanes as in the force loop.
ContactCoefficients random_coefficients(std::mt19937_64& random) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  ContactCoefficients c;
  const double mu_choices[] = {0.0, 1e-3, 0.1, 0.5, 1.0, 10.0};
  c.mu = random() % 2 == 0 ? mu_choices[random() % 6] : 2.0 * unit(random);
  if (random() % 2 == 0) {
    c.kn = 0.5 + 1.5 * unit(random);
    c.kt = 2.0 * unit(random);
    c.eta_n = 2.0 * unit(random);
    c.eta_t = 2.0 * unit(random);
  }
  return c;
}

// A random touching pair with r > 0: shallow to deep overlaps, slow to fast relative motion,
// zero and non-zero histories, so that contacts stick and slide.
void random_contact(std::mt19937_64& random, Lanes& lanes, int lane) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::uniform_real_distribution<double> symmetric(-1.0, 1.0);
  const double scales[] = {1e-6, 1e-3, 0.1, 1.0};
  auto scale = [&] { return scales[random() % 4]; };
  const double di = random() % 3 == 0 ? 0.5 + unit(random) : (random() % 2 == 0 ? 1.0 : 1.0 / 1.4);
  const double dj = random() % 3 == 0 ? 0.5 + unit(random) : (random() % 2 == 0 ? 1.0 : 1.0 / 1.4);
  const double dij = 0.5 * (di + dj);
  double dx = 0.0, dy = 0.0, r2 = 0.0;
  do {
    const double depth = random() % 4 == 0 ? 1e-12 : scale() * 0.9 * unit(random);
    const double r = dij * (1.0 - depth);
    const double angle = 2.0 * 3.141592653589793 * unit(random);
    dx = r * std::cos(angle);
    dy = r * std::sin(angle);
    r2 = dx * dx + dy * dy;
  } while (!(r2 > 0.0 && r2 < dij * dij));
  lanes.dx[lane] = dx;
  lanes.dy[lane] = dy;
  lanes.r2[lane] = r2;
  lanes.dij[lane] = dij;
  lanes.di[lane] = di;
  lanes.dj[lane] = dj;
  lanes.dvx[lane] = scale() * symmetric(random);
  lanes.dvy[lane] = scale() * symmetric(random);
  lanes.wi[lane] = scale() * symmetric(random);
  lanes.wj[lane] = scale() * symmetric(random);
  lanes.ut[lane] = random() % 4 == 0 ? 0.0 : 0.3 * scale() * symmetric(random);
}

std::string describe(const ContactCoefficients& c, const Lanes& in, int lane, double dt) {
  char buffer[512];
  std::snprintf(buffer, sizeof buffer,
                "kn %a kt %a eta_n %a eta_t %a mu %a dt %a dx %a dy %a r2 %a dij %a dv (%a, %a) "
                "d (%a, %a) w (%a, %a) u_t %a",
                c.kn, c.kt, c.eta_n, c.eta_t, c.mu, dt, in.dx[lane], in.dy[lane], in.r2[lane],
                in.dij[lane], in.dvx[lane], in.dvy[lane], in.di[lane], in.dj[lane], in.wi[lane],
                in.wj[lane], in.ut[lane]);
  return buffer;
}

struct Counts {
  int sticking = 0;
  int sliding = 0;
  int frictionless_mu = 0;  // lanes with mu = 0
};

// Evaluates `groups` random groups of four both ways; every field must have the same bits.
template <bool kFrictional>
Counts compare_on_random_contacts(uint64_t seed, int groups) {
  std::mt19937_64 random(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  Counts counts;
  for (int g = 0; g < groups; ++g) {
    const ContactCoefficients c = random_coefficients(random);
    const double dt = random() % 2 == 0 ? 0.05 : 0.001 + 0.059 * unit(random);
    Lanes in;
    for (int lane = 0; lane < 4; ++lane) random_contact(random, in, lane);
    const LaneResults v = evaluate_vector<kFrictional>(c, in, dt);
    for (int lane = 0; lane < 4; ++lane) {
      double ut = in.ut[lane];
      const ContactResult s = evaluate_contact<kFrictional, contract::ContactLaw::kPaper>(
          c, in.dx[lane], in.dy[lane], in.r2[lane], in.dij[lane], in.dvx[lane], in.dvy[lane],
          in.di[lane], in.dj[lane], in.wi[lane], in.wj[lane], 1.0, dt, ut);
      const std::string where = describe(c, in, lane, dt);
      const struct {
        const char* name;
        double scalar, vector;
      } fields[] = {
          {"nx", s.nx, v.nx[lane]},
          {"ny", s.ny, v.ny[lane]},
          {"fx", s.fx, v.fx[lane]},
          {"fy", s.fy, v.fy[lane]},
          {"torque_i", s.torque_i, v.torque_i[lane]},
          {"torque_j", s.torque_j, v.torque_j[lane]},
          {"arm_i", s.arm_i, v.arm_i[lane]},
          {"arm_j", s.arm_j, v.arm_j[lane]},
          {"normal_damping", s.normal_damping, v.normal_damping[lane]},
          {"tangential_dissipative", s.tangential_dissipative, v.tangential_dissipative[lane]},
          {"sliding_loss_rate", s.sliding_loss_rate, v.sliding_loss_rate[lane]},
          {"history", ut, v.history[lane]},
      };
      for (const auto& field : fields) {
        EXPECT_EQ(bits(field.scalar), bits(field.vector))
            << field.name << ": scalar " << field.scalar << " vector " << field.vector << " at "
            << where;
        if (bits(field.scalar) != bits(field.vector)) return counts;
      }
      const uint64_t sliding_bits = bits(v.sliding[lane]);
      EXPECT_EQ(sliding_bits, s.sliding ? ~uint64_t{0} : uint64_t{0}) << "sliding at " << where;
      if (s.sliding) {
        counts.sliding += 1;
      } else {
        counts.sticking += 1;
      }
      if (c.mu == 0.0) counts.frictionless_mu += 1;
    }
  }
  return counts;
}

TEST(VectorLaw, FrictionalLanesAreBitIdenticalToTheScalarLaw) {
  if (!__builtin_cpu_supports("avx2")) GTEST_SKIP() << "this CPU has no AVX2";
  const Counts counts = compare_on_random_contacts<true>(20261218, 50000);
  if (::testing::Test::HasFailure()) return;  // the first mismatch says it all
  // Both branches of the Coulomb test, and mu = 0 (which always slides), are exercised.
  EXPECT_GT(counts.sticking, 20000);
  EXPECT_GT(counts.sliding, 20000);
  EXPECT_GT(counts.frictionless_mu, 5000);
}

TEST(VectorLaw, FrictionlessLanesAreBitIdenticalToTheScalarLaw) {
  if (!__builtin_cpu_supports("avx2")) GTEST_SKIP() << "this CPU has no AVX2";
  const Counts counts = compare_on_random_contacts<false>(42, 20000);
  if (::testing::Test::HasFailure()) return;
  EXPECT_EQ(counts.sliding, 0);
}

#else

TEST(VectorLaw, FrictionalLanesAreBitIdenticalToTheScalarLaw) {
  GTEST_SKIP() << "the AVX2 law exists on x86-64 only";
}

#endif

}  // namespace
}  // namespace granrheo::engine::detail
