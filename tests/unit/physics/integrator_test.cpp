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
                                                               : 13;
  // One initial evaluation; the event landing costs one more trial step.
  EXPECT_GE(st.rhs_evals, per * tries);
  EXPECT_LE(st.rhs_evals, per * (tries + 1) + 2);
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
                                           IntegratorKind::kRkf78),
                         [](const auto& param_info) {
                           return std::string(integratorName(param_info.param));
                         });

TEST(IntegratorNames, RoundTrip) {
  for (auto k : {IntegratorKind::kRk4, IntegratorKind::kDopri5, IntegratorKind::kRkf78}) {
    auto p = parseIntegrator(integratorName(k));
    ASSERT_TRUE(p);
    EXPECT_EQ(*p, k);
  }
  EXPECT_FALSE(parseIntegrator("euler"));
}

}  // namespace
}  // namespace relcam::physics
