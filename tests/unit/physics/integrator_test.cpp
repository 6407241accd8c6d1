#include "relcam/physics/integrator.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace relcam::physics {
namespace {

/// Harmonic oscillator y'' = -y, stopped at l = L via the event (l is the third component).
struct Oscillator {
  using State = std::array<double, 3>;
  double stop = 10.0;
  void rhs(const State& y, State& dy) const { dy = {y[1], -y[0], 1.0}; }
  double maxStep(const State&, const State&) const {
    return std::numeric_limits<double>::infinity();
  }
  double event(const State& y) const { return y[2] - stop; }
  Flight check(const State& y, const State&) const {
    return y[2] >= stop - 1e-12 ? Flight::kEscaped : Flight::kContinue;
  }
};

class IntegratorTest : public ::testing::TestWithParam<IntegratorKind> {};

TEST_P(IntegratorTest, ErrorFollowsTolerance) {
  double prev_err = 1.0;
  for (double tol : {1e-6, 1e-9, 1e-12}) {
    Oscillator sys;
    std::array<double, 3> y{1.0, 0.0, 0.0};
    IntegratorConfig cfg;
    cfg.kind = GetParam();
    cfg.rtol = cfg.atol = tol;
    IntegrationStats st;
    ASSERT_EQ(integrate(sys, y, 0.1, cfg, st), Flight::kEscaped);
    // The event lands exactly on l = 10.
    EXPECT_NEAR(y[2], 10.0, 1e-12);
    const double err = std::abs(y[0] - std::cos(10.0));
    EXPECT_LT(err, 1e3 * tol) << "tol " << tol;
    EXPECT_LT(err, prev_err);
    prev_err = err;
    EXPECT_GT(st.steps, 0u);
  }
}

TEST_P(IntegratorTest, EvaluationsPerStepMatchTheMethod) {
  Oscillator sys;
  std::array<double, 3> y{1.0, 0.0, 0.0};
  IntegratorConfig cfg;
  cfg.kind = GetParam();
  cfg.rtol = cfg.atol = 1e-8;
  IntegrationStats st;
  integrate(sys, y, 0.1, cfg, st);
  const unsigned tries = st.steps + st.rejected;
  const unsigned per = GetParam() == IntegratorKind::kRk4      ? 11
                       : GetParam() == IntegratorKind::kDopri5 ? 6
                       : GetParam() == IntegratorKind::kDop853 ? 12
                                                               : 13;
  // One initial evaluation; the event landing costs one more trial step per pass, and repeats
  // (up to 4 passes, integrate()) while the exact partial step still overshoots.
  EXPECT_GE(st.rhs_evals, per * tries);
  EXPECT_LE(st.rhs_evals, per * (tries + 4) + 5);
}

TEST_P(IntegratorTest, WorkBudgetFlagsTrapped) {
  Oscillator sys;
  sys.stop = 1e9;
  std::array<double, 3> y{1.0, 0.0, 0.0};
  IntegratorConfig cfg;
  cfg.kind = GetParam();
  cfg.max_steps = 50;
  IntegrationStats st;
  EXPECT_EQ(integrate(sys, y, 0.1, cfg, st), Flight::kTrapped);
  EXPECT_EQ(st.steps, 50u);
}

INSTANTIATE_TEST_SUITE_P(All, IntegratorTest,
                         ::testing::Values(IntegratorKind::kRk4, IntegratorKind::kDopri5,
                                           IntegratorKind::kRkf78, IntegratorKind::kDop853),
                         [](const auto& param_info) {
                           return std::string(integratorName(param_info.param));
                         });

/// The oscillator without an event: each problem carries its own stop (y[3], constant) and
/// check() ends it after the step that passes it.
struct FreeOscillator {
  using State = std::array<double, 4>;
  static constexpr std::size_t kErrorComponents = 2;
  void rhs(const State& y, State& dy) const { dy = {y[1], -y[0], 1.0, 0.0}; }
  double maxStep(const State&, const State&) const { return 0.7; }
  Flight check(const State& y, const State&) const {
    return y[2] >= y[3] ? Flight::kEscaped : Flight::kContinue;
  }
};

TEST_P(IntegratorTest, ManyProblemsInLanesMatchOneByOne) {
  // 11 problems of different lengths (not a multiple of the lanes, so lanes refill and drain),
  // three of them beyond the work budget: integrateMany must give integrate's results bit for
  // bit, in every lane configuration.
  FreeOscillator sys;
  IntegratorConfig cfg;
  cfg.kind = GetParam();
  cfg.rtol = cfg.atol = 1e-8;
  cfg.max_steps = 1000;  // enough for l = 31 with every method; not for l = 1e6 (0.7 per step)
  const auto start = [](std::size_t i, std::array<double, 4>& y, double& h0) {
    y = {1.0, 0.1 * static_cast<double>(i), 0.0, i % 4 == 3 ? 1e6 : 1.0 + 3.0 * i};
    h0 = 0.01 * (1 + i % 3);
  };
  constexpr std::size_t n = 11;
  struct Out {
    Flight fl = Flight::kContinue;
    std::array<double, 4> y{};
    IntegrationStats st;
    int calls = 0;
  };
  std::array<Out, n> one, many;
  for (std::size_t i = 0; i < n; ++i) {
    double h0 = 0;
    start(i, one[i].y, h0);
    one[i].fl = integrate(sys, one[i].y, h0, cfg, one[i].st);
  }
  integrateMany<FreeOscillator, 4>(
      sys, n, cfg, start,
      [&](std::size_t i, Flight fl, const std::array<double, 4>& y, const IntegrationStats& st) {
        many[i].fl = fl;
        many[i].y = y;
        many[i].st = st;
        ++many[i].calls;
      });
  int trapped = 0;
  for (std::size_t i = 0; i < n; ++i) {
    EXPECT_EQ(many[i].calls, 1) << i;
    EXPECT_EQ(many[i].fl, one[i].fl) << i;
    trapped += one[i].fl == Flight::kTrapped;
    for (int c = 0; c < 4; ++c) EXPECT_EQ(many[i].y[c], one[i].y[c]) << i << " " << c;
    EXPECT_EQ(many[i].st.steps, one[i].st.steps) << i;
    EXPECT_EQ(many[i].st.rejected, one[i].st.rejected) << i;
    EXPECT_EQ(many[i].st.rhs_evals, one[i].st.rhs_evals) << i;
    if (one[i].fl == Flight::kEscaped) {
      EXPECT_NEAR(one[i].y[0], std::cos(one[i].y[2]) + 0.1 * i * std::sin(one[i].y[2]), 1e-5);
    }
  }
  EXPECT_EQ(trapped, 2);  // problems 3 and 7 run into max_steps
  int none = 0;
  integrateMany<FreeOscillator, 4>(
      sys, 0, cfg, start,
      [&](std::size_t, Flight, const std::array<double, 4>&, const IntegrationStats&) { ++none; });
  EXPECT_EQ(none, 0);
}

TEST(IntegratorNames, RoundTrip) {
  for (auto k : {IntegratorKind::kRk4, IntegratorKind::kDopri5, IntegratorKind::kRkf78,
                 IntegratorKind::kDop853}) {
    auto p = parseIntegrator(integratorName(k));
    ASSERT_TRUE(p);
    EXPECT_EQ(*p, k);
  }
  EXPECT_FALSE(parseIntegrator("euler"));
}

}  // namespace
}  // namespace relcam::physics
