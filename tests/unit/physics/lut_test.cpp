#include "relcam/physics/lut.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <numbers>
#include <random>

#include "relcam/physics/schwarzschild.h"

namespace relcam::physics {
namespace {

constexpr double kPi = std::numbers::pi;

std::unique_ptr<AberrationMap> mapOf(MetricKind kind, double p1, double p2 = 0.0) {
  MetricParams p;
  p.kind = kind;
  switch (kind) {
    case MetricKind::kMinkowski: p.beta = p1; break;
    case MetricKind::kSchwarzschild: p.r_obs = p1; break;
    case MetricKind::kKerr:
      p.a = p1;
      p.r_obs = p2;
      break;
    case MetricKind::kAlcubierre: p.v = p1; break;
  }
  auto m = makeAberrationMap(p);
  EXPECT_TRUE(m) << m.error().message;
  return std::move(*m);
}

/// Max |table - map| over random angles outside the edge guard band.
double maxTableError(const AberrationTable& t, const AberrationMap& m, int n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, kPi);
  double worst = 0.0;
  for (int i = 0; i < n; ++i) {
    const double th = u(rng);
    bool near_edge = false;
    for (const auto& s : t.segments())
      near_edge |= std::abs(th - s.end) < 10 * kEdgeGuard && s.end < kPi;
    if (near_edge) continue;
    const RayResult a = t.eval(th), b = m.eval(th);
    EXPECT_EQ(a.status, b.status) << th;
    if (!b.escaped() || !a.escaped()) continue;
    worst =
        std::max({worst, std::abs(a.theta_src - b.theta_src), std::abs(a.delta_phi - b.delta_phi)});
    EXPECT_NEAR(std::log(a.freq_ratio), std::log(b.freq_ratio), 1.5 * kRatioBudget) << th;
  }
  return worst;
}

struct LutCase {
  std::string name;
  MetricKind kind;
  double p1, p2;
};

class LutTest : public ::testing::TestWithParam<std::tuple<LutCase, Interpolation>> {};

TEST_P(LutTest, MeetsBudgetAtIndependentPoints) {
  const auto& [c, interp] = GetParam();
  auto m = mapOf(c.kind, c.p1, c.p2);
  LutBuildOptions o;
  o.budget_rad = 1e-5;
  o.interpolation = interp;
  auto t = AberrationTable::build(*m, o);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_LE(t->info().max_error_rad, o.budget_rad);
  EXPECT_GT(t->info().check_points, 0u);
  // Independent random points: allow a factor 2 over the self-check (the check sees 2 points
  // per interval, not the true maximum).
  EXPECT_LE(maxTableError(*t, *m, 400, 7), 2.0 * o.budget_rad);
}

INSTANTIATE_TEST_SUITE_P(
    All, LutTest,
    ::testing::Combine(::testing::Values(LutCase{"sr", MetricKind::kMinkowski, 0.9, 0},
                                         LutCase{"schw10", MetricKind::kSchwarzschild, 10, 0},
                                         LutCase{"schw2001", MetricKind::kSchwarzschild, 2.001, 0},
                                         LutCase{"kerr", MetricKind::kKerr, 0.998, 3},
                                         LutCase{"warp08", MetricKind::kAlcubierre, 0.8, 0},
                                         LutCase{"warp5", MetricKind::kAlcubierre, 5, 0}),
                       ::testing::Values(Interpolation::kLinear, Interpolation::kCubic)),
    [](const auto& param_info) {
      return std::get<0>(param_info.param).name + "_" +
             std::string(interpolationName(std::get<1>(param_info.param)));
    });

TEST(Lut, ShadowEdgeIsTheCriticalAngleAndNeverInterpolated) {
  auto m = mapOf(MetricKind::kSchwarzschild, 10);
  LutBuildOptions o;
  o.budget_rad = 1e-6;
  auto t = AberrationTable::build(*m, o);
  ASSERT_TRUE(t);
  ASSERT_EQ(t->segments().size(), 2u);
  const double tc = schwarzschildCriticalAngle(10);
  EXPECT_EQ(t->segments()[0].end, tc);
  EXPECT_EQ(t->segments()[1].status, RayStatus::kCaptured);
  EXPECT_EQ(t->eval(std::nextafter(tc, 4.0)).status, RayStatus::kCaptured);
  EXPECT_TRUE(t->eval(tc - 1e-6).escaped());
  // Near the edge the log-coordinate table still tracks the divergence.
  for (double d : {1e-3, 1e-5, 1e-7}) {
    const double th = tc - d;
    EXPECT_NEAR(t->eval(th).theta_src, m->eval(th).theta_src, 1e-6) << d;
  }
}

TEST(Lut, WarpJustAboveLightSpeedIsTrappedOnlyAtPi) {
  // At v slightly above 1 only theta_obs = pi itself is trapped: the escaped segment ends at pi
  // and must be sampled short of it (this failed to build before the log coordinate covered it).
  for (double v : {1.0136, 1.05}) {
    auto m = mapOf(MetricKind::kAlcubierre, v);
    LutBuildOptions o;
    o.budget_rad = 1e-5;
    auto t = AberrationTable::build(*m, o);
    ASSERT_TRUE(t) << v << ": " << t.error().describe();
    ASSERT_GE(t->segments().size(), 2u);
    EXPECT_EQ(t->segments().back().status, RayStatus::kTrapped);
    EXPECT_EQ(t->eval(M_PI).status, RayStatus::kTrapped);
    const double th = t->segments()[0].end - 1e-6;
    EXPECT_NEAR(t->eval(th).theta_src, m->eval(th).theta_src, 1e-5) << v;
    // The table reads back (a trapped point at pi once made the file unreadable: relcam lut
    // wrote what relcam lut --info refused, and the table cache rebuilt it every time).
    auto back = AberrationTable::parse(t->serialize());
    ASSERT_TRUE(back) << v << ": " << back.error().describe();
    EXPECT_EQ(back->segments().size(), t->segments().size());
  }
  for (double v : {1.01}) {  // the warp ramp's frame 6 at a 1080p budget: [pi, pi] trapped
    auto m = mapOf(MetricKind::kAlcubierre, v);
    LutBuildOptions o;
    o.budget_rad = 2.05e-5;
    auto t = AberrationTable::build(*m, o);
    ASSERT_TRUE(t) << t.error().describe();
    auto back = AberrationTable::parse(t->serialize());
    ASSERT_TRUE(back) << back.error().describe();
    EXPECT_EQ(back->eval(M_PI).status, RayStatus::kTrapped);
  }
}

TEST(Lut, AdaptiveNeedsFewerSamplesThanUniform) {
  auto m = mapOf(MetricKind::kSchwarzschild, 10);
  LutBuildOptions o;
  o.budget_rad = 1e-6;
  o.interpolation = Interpolation::kLinear;
  auto a = AberrationTable::build(*m, o);
  o.sampling = Sampling::kUniform;
  auto u = AberrationTable::build(*m, o);
  ASSERT_TRUE(a && u);
  EXPECT_LT(a->samples().size(), u->samples().size());
}

TEST(Lut, SlopeOfTableMatchesConformalIdentity) {
  // Special relativity: dtheta_src/dtheta_obs = freq_ratio.
  auto m = mapOf(MetricKind::kMinkowski, 0.8);
  LutBuildOptions o;
  o.budget_rad = 1e-8;
  auto t = AberrationTable::build(*m, o);
  ASSERT_TRUE(t);
  for (double th : {0.1, 0.7, 1.6, 2.9}) {
    const RayResult r = t->eval(th);
    EXPECT_NEAR(r.slope, r.freq_ratio, 1e-4 * r.freq_ratio) << th;
  }
}

class LutFile : public ::testing::Test {
 protected:
  void SetUp() override {
    map_ = mapOf(MetricKind::kKerr, 0.9, 6.0);
    LutBuildOptions o;
    o.budget_rad = 1e-4;
    auto t = AberrationTable::build(*map_, o);
    ASSERT_TRUE(t);
    table_ = std::move(*t);
    bytes_ = table_.serialize();
  }
  std::unique_ptr<AberrationMap> map_;
  AberrationTable table_;
  std::vector<std::byte> bytes_;
};

TEST_F(LutFile, RoundTripIsExact) {
  auto t = AberrationTable::parse(bytes_);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_EQ(t->samples().size(), table_.samples().size());
  EXPECT_EQ(t->info().param_hash, table_.info().param_hash);
  for (double th = 0.0; th <= kPi; th += 0.01) {
    const RayResult a = t->eval(th), b = table_.eval(th);
    EXPECT_EQ(a.status, b.status);
    if (a.escaped()) {
      EXPECT_EQ(a.theta_src, b.theta_src);
      EXPECT_EQ(a.delta_phi, b.delta_phi);
    }
  }
  EXPECT_EQ(t->serialize(), bytes_);
}

TEST_F(LutFile, EveryTruncationIsACleanError) {
  for (std::size_t n = 0; n < bytes_.size(); n += (n < 256 ? 1 : 97)) {
    auto t = AberrationTable::parse(std::span(bytes_.data(), n));
    ASSERT_FALSE(t) << n;
    EXPECT_EQ(t.error().code, ErrorCode::kCorrupt);
  }
}

TEST_F(LutFile, FlippedBitsAreDetected) {
  std::mt19937 rng(3);
  for (int i = 0; i < 300; ++i) {
    auto b = bytes_;
    const std::size_t at = rng() % b.size();
    b[at] ^= std::byte{static_cast<unsigned char>(1u << (rng() % 8))};
    auto t = AberrationTable::parse(b);
    EXPECT_FALSE(t) << "flip at " << at;
  }
}

TEST_F(LutFile, VersionAndMagicAreChecked) {
  auto b = bytes_;
  b[0] = std::byte{'X'};
  auto t = AberrationTable::parse(b);
  ASSERT_FALSE(t);
  EXPECT_NE(t.error().message.find("magic"), std::string::npos);
  b = bytes_;
  const std::uint32_t v2 = 2;
  std::memcpy(b.data() + 8, &v2, 4);
  t = AberrationTable::parse(b);
  ASSERT_FALSE(t);
  EXPECT_EQ(t.error().code, ErrorCode::kUnsupported);
}

TEST_F(LutFile, SaveLoadAndMissingFile) {
  const auto path = std::filesystem::temp_directory_path() / "relcam-lut-test.lut";
  ASSERT_TRUE(table_.save(path));
  auto t = AberrationTable::load(path);
  ASSERT_TRUE(t);
  EXPECT_EQ(t->serialize(), bytes_);
  auto missing = AberrationTable::load(path.string() + ".nope");
  EXPECT_FALSE(missing);
  std::filesystem::remove(path);
}

TEST(LutHash, DependsOnEveryParameter) {
  MetricParams p;
  p.kind = MetricKind::kKerr;
  p.a = 0.5;
  p.r_obs = 4;
  LutBuildOptions o;
  const auto h = lutParamHash(p, "rkf78", 1e-11, o);
  EXPECT_EQ(h, lutParamHash(p, "rkf78", 1e-11, o));
  auto q = p;
  q.a = 0.50000000001;
  EXPECT_NE(h, lutParamHash(q, "rkf78", 1e-11, o));
  EXPECT_NE(h, lutParamHash(p, "dopri5", 1e-11, o));
  o.budget_rad *= 2;
  EXPECT_NE(h, lutParamHash(p, "rkf78", 1e-11, o));
}

}  // namespace
}  // namespace relcam::physics
