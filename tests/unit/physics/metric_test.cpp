// Checks every Spacetime's analytic pieces against independent computations: the inverse metric
// against the metric, its analytic derivatives against finite differences (tests only), the
// Hamiltonian-gradient overrides against the generic contraction, the tetrad's orthonormality
// and the null backward ray.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <numbers>

#include "relcam/physics/aberration.h"
#include "relcam/physics/alcubierre.h"
#include "relcam/physics/kerr.h"
#include "relcam/physics/minkowski.h"
#include "relcam/physics/schwarzschild.h"

namespace relcam::physics {
namespace {

struct Case {
  std::string name;
  std::shared_ptr<Spacetime> st;
  Vec4 x;  // a generic point off every symmetry axis
};

std::vector<Case> cases() {
  return {
      {"minkowski", std::make_shared<BoostedMinkowski>(0.7), {0.0, 1.0, 2.0, 3.0}},
      {"schwarzschild", std::make_shared<Schwarzschild>(10.0), {0.0, 7.3, 1.1, 0.4}},
      {"kerr", std::make_shared<KerrAxis>(0.9, 5.0), {0.0, 2.1, -1.7, 3.3}},
      {"kerr_near_axis", std::make_shared<KerrAxis>(0.998, 3.0), {0.0, 1e-7, 2e-7, 3.5}},
      {"alcubierre", std::make_shared<Alcubierre>(2.0, 8.0, 1.0), {0.0, 0.8, 0.5, -0.2}},
  };
}

class MetricTest : public ::testing::TestWithParam<Case> {};

TEST_P(MetricTest, InverseTimesMetricIsIdentity) {
  const auto& c = GetParam();
  Mat4 g, gi;
  c.st->metric(c.x, g);
  c.st->inverseMetric(c.x, gi, nullptr);
  for (int a = 0; a < 4; ++a) {
    for (int b = 0; b < 4; ++b) {
      double s = 0;
      for (int m = 0; m < 4; ++m) s += g[a][m] * gi[m][b];
      EXPECT_NEAR(s, a == b ? 1.0 : 0.0, 1e-12) << a << b;
    }
  }
}

TEST_P(MetricTest, AnalyticDerivativesMatchFiniteDifferences) {
  const auto& c = GetParam();
  Mat4 gi;
  std::array<Mat4, 4> d;
  c.st->inverseMetric(c.x, gi, &d);
  for (int al = 1; al < 4; ++al) {
    const double h = 1e-6 * std::max(1.0, std::abs(c.x[al]));
    Vec4 xp = c.x, xm = c.x;
    xp[al] += h;
    xm[al] -= h;
    Mat4 gp, gm;
    c.st->inverseMetric(xp, gp, nullptr);
    c.st->inverseMetric(xm, gm, nullptr);
    for (int m = 0; m < 4; ++m) {
      for (int n = 0; n < 4; ++n) {
        const double fd = (gp[m][n] - gm[m][n]) / (2 * h);
        EXPECT_NEAR(d[al][m][n], fd, 1e-6 * (1.0 + std::abs(fd))) << al << m << n;
      }
    }
  }
}

TEST_P(MetricTest, GradientOverrideMatchesGenericContraction) {
  const auto& c = GetParam();
  const Vec4 k{0.9, -0.3, 0.5, 0.2};
  Vec4 dx, dk, gdx, gdk;
  c.st->hamiltonianGradient(c.x, k, dx, dk);
  c.st->Spacetime::hamiltonianGradient(c.x, k, gdx, gdk);
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(dk[i], gdk[i], 1e-12 * (1 + std::abs(gdk[i])));
    EXPECT_NEAR(dx[i], gdx[i], 1e-11 * (1 + std::abs(gdx[i])));
  }
}

TEST_P(MetricTest, TetradIsOrthonormalAndRaysAreNull) {
  const auto& c = GetParam();
  const Mat4 e = c.st->observerTetrad();
  Mat4 g;
  c.st->metric(c.st->observerPosition(), g);
  for (int a = 0; a < 4; ++a) {
    for (int b = 0; b < 4; ++b) {
      double s = 0;
      for (int m = 0; m < 4; ++m)
        for (int n = 0; n < 4; ++n) s += g[m][n] * e[a][m] * e[b][n];
      EXPECT_NEAR(s, a == b ? (a == 0 ? -1.0 : 1.0) : 0.0, 1e-12) << a << b;
    }
  }
  for (double th : {0.0, 0.3, 1.5707963267948966, 2.5, 3.141592653589793}) {
    const PhasePoint p = c.st->backwardRay(th, 0.7);
    EXPECT_NEAR(c.st->hamiltonian(p.x, p.k), 0.0, 1e-14);
  }
}

INSTANTIATE_TEST_SUITE_P(All, MetricTest, ::testing::ValuesIn(cases()),
                         [](const auto& param_info) { return param_info.param.name; });

TEST(Kerr, RadiusAndHorizons) {
  KerrAxis k(0.6, 5.0);
  // On the axis the KS radius is |z|; in the equatorial plane r^2 = rho^2 - a^2.
  EXPECT_NEAR(k.ksRadius(0, 0, 4.0), 4.0, 1e-15);
  EXPECT_NEAR(k.ksRadius(3.0, 4.0, 0.0), std::sqrt(25.0 - 0.36), 1e-14);
  EXPECT_NEAR(kerrOuterHorizon(0.6), 1.8, 1e-15);
  EXPECT_NEAR(kerrPolarPhotonOrbit(0.0), 3.0, 1e-14);
  EXPECT_NEAR(kerrPolarPhotonOrbit(1.0), 1.0 + std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(kerrPolarPhotonOrbit(0.998), 2.417615, 1e-6);  // physics.md
  EXPECT_NEAR(kerrCriticalAngle(0.998, 3.0), 1.832357, 1e-6);
  EXPECT_NEAR(kerrCriticalAngle(0.998, 10.0), 2.696612, 1e-6);
  EXPECT_NEAR(kerrCriticalAngle(0.0, 10.0), schwarzschildCriticalAngle(10.0), 1e-13);
  // BL -> KS azimuth offset: h(3) at a = 0.998 is -0.178 (physics.md), smooth at a -> 1.
  EXPECT_NEAR(kerrTwistOffset(0.998, 3.0), -0.178, 5e-4);
  EXPECT_NEAR(kerrTwistOffset(1.0 - 1e-12, 3.0), kerrTwistOffset(1.0, 3.0), 1e-5);
}

TEST(Alcubierre, WallShape) {
  Alcubierre w(1.0, 8.0, 1.0);
  double f, fp;
  w.shape(0.0, f, fp);
  EXPECT_DOUBLE_EQ(f, 1.0);
  EXPECT_DOUBLE_EQ(fp, 0.0);
  w.shape(1.0, f, fp);
  EXPECT_NEAR(f, 0.5, 1e-6);
  w.shape(20.0, f, fp);
  EXPECT_LT(std::abs(f), 1e-15);
  // f' against a central difference.
  for (double r : {0.3, 0.9, 1.0, 1.2, 2.0}) {
    double fa, fb, d;
    w.shape(r + 1e-6, fa, d);
    w.shape(r - 1e-6, fb, d);
    w.shape(r, f, fp);
    EXPECT_NEAR(fp, (fa - fb) / 2e-6, 1e-6);
  }
}

}  // namespace
}  // namespace relcam::physics

namespace relcam::physics {
namespace {

// Kerr's closed form at and beside 90 degrees, where the observer sits at the ray's turning
// point. The integrand 1 / sqrt(S) met S = 0 at u_o in floating point and tanh-sinh threw
// (boost::math::evaluation_error, which crashed relcam map and the renderer's worker at
// theta_obs = pi / 2 for a = 0.9 and r_obs = 8.47). Within 1e-5 rad of 90 deg, S(u_o), a
// difference of O(1) terms, also cost up to 2.4e-8 rad. It now agrees with the reduced ODE to
// 1e-13 there (measured), on both sides.
TEST(Kerr, ClosedFormAtTheTurningPointMatchesTheOde) {
  const double half = std::numbers::pi / 2;
  for (const double r : {10.0, 8.474576271186441, 6.525423728813559, 5.0, 3.5}) {
    KerrQuadrature q(0.9, r);
    auto ode = makeAberrationMap(MetricParams::kerr(0.9, r), MapMethod::kDop853, 1e-12);
    ASSERT_TRUE(ode) << ode.error().describe();
    for (const double th : {half - 1e-3, half - 1e-5, half - 1e-9, half - 1e-15, half, half + 1e-15,
                            half + 1e-9, half + 1e-5, half + 1e-3}) {
      const RayResult c = q.eval(th);
      ASSERT_TRUE(c.escaped()) << "r " << r << " theta " << th;
      const RayResult o = (*ode)->eval(th);
      ASSERT_TRUE(o.escaped());
      EXPECT_NEAR(c.theta_src, o.theta_src, 1e-11) << "r " << r << " theta " << th;
      EXPECT_NEAR(c.delta_phi, o.delta_phi, 1e-11) << "r " << r << " theta " << th;
    }
    // theta_src has a finite slope across 90 deg: 2e-9 apart gives a few 1e-9.
    EXPECT_NEAR(q.eval(half - 1e-9).theta_src, q.eval(half + 1e-9).theta_src, 1e-8) << r;
  }
}

}  // namespace
}  // namespace relcam::physics
