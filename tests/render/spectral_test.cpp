// Unit tests of render/spectral (docs/colour.md): CMFs, matrix, Smits basis, the D^5 / D^4
// exponents, round trip, shift direction, homogeneity, the table and the GLSL constant.

#include "relcam/spectral/spectral.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cfloat>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace sp = relcam::spectral;

namespace {

// Colours of the round-trip and table tests: greys, primaries, secondaries, sky, foliage, skin.
std::vector<Eigen::Vector3f> palette() {
  return {{1.0f, 1.0f, 1.0f},       {0.18f, 0.18f, 0.18f}, {0.01f, 0.01f, 0.01f},
          {1.0f, 0.0f, 0.0f},       {0.0f, 1.0f, 0.0f},    {0.0f, 0.0f, 1.0f},
          {0.0f, 1.0f, 1.0f},       {1.0f, 0.0f, 1.0f},    {1.0f, 1.0f, 0.0f},
          {0.242f, 0.617f, 0.831f}, {0.30f, 0.50f, 0.90f}, {0.09f, 0.15f, 0.03f},
          {0.08f, 0.20f, 0.04f},    {0.62f, 0.40f, 0.29f}, {0.9f, 0.1f, 0.5f}};
}

double relErr(const Eigen::Vector3f& a, const Eigen::Vector3f& b) {
  const double ref = std::max(static_cast<double>(b.cwiseAbs().maxCoeff()), 1e-300);
  return static_cast<double>((a - b).cwiseAbs().maxCoeff()) / ref;
}

bool finiteNonNegative(const Eigen::Vector3f& c) {
  for (int i = 0; i < 3; ++i)
    if (!std::isfinite(c(i)) || c(i) < 0.0f) return false;
  return true;
}

// Composite Simpson of f over [a, b] with 2m panels.
template <class F>
double simpson(const F& f, double a, double b, int m) {
  const double h = (b - a) / (2 * m);
  double s = f(a) + f(b);
  for (int i = 1; i < 2 * m; ++i) s += (i % 2 ? 4.0 : 2.0) * f(a + i * h);
  return s * h / 3.0;
}

// Integral of a spectrum that is smooth between the Smits knots (scaled by 1/ratio).
template <class F>
double integrateKnots(const F& f, double ratio) {
  const double step = (sp::kSmitsMaxNm - sp::kSmitsMinNm) / (sp::kSmitsSamples - 1);
  double s = 0.0;
  for (int k = 0; k + 1 < sp::kSmitsSamples; ++k) {
    const double a = (sp::kSmitsMinNm + k * step) / ratio, b = a + step / ratio;
    s += simpson(f, a, b, 200);
  }
  return s;
}

}  // namespace

// ---- CIE 1931 CMFs (Wyman-Sloan-Shirley multi-lobe fit) -------------------------------------

TEST(SpectralCmf, MatchesTabulatedCie1931) {
  // CIE 1931 2-degree table (5 nm table values).
  struct Row {
    double nm, x, y, z;
  };
  const Row kCie[] = {
      {400, 0.01431, 0.000396, 0.06785}, {420, 0.13438, 0.00400, 0.64560},
      {440, 0.34828, 0.02300, 1.74706},  {445, 0.34810, 0.02980, 1.78260},
      {460, 0.29080, 0.06000, 1.66920},  {480, 0.09564, 0.13902, 0.81295},
      {500, 0.00490, 0.32300, 0.27200},  {520, 0.06327, 0.71000, 0.07825},
      {540, 0.29040, 0.95400, 0.02030},  {555, 0.51205, 1.00000, 0.00575},
      {560, 0.59450, 0.99500, 0.00390},  {580, 0.91630, 0.87000, 0.00165},
      {600, 1.06220, 0.63100, 0.00080},  {620, 0.85445, 0.38100, 0.00019},
      {640, 0.44790, 0.17500, 0.00002},  {660, 0.16490, 0.06100, 0.00000},
      {680, 0.04677, 0.01700, 0.00000},  {700, 0.01136, 0.00410, 0.00000},
  };
  double worst = 0.0;
  for (const Row& r : kCie) {
    const Eigen::Vector3d c = sp::cie1931Cmf(r.nm);
    worst = std::max({worst, std::abs(c.x() - r.x), std::abs(c.y() - r.y), std::abs(c.z() - r.z)});
  }
  // Measured 0.0129 (z-bar at 440 nm).
  EXPECT_LT(worst, 0.02);
  // Peaks: x-bar 1.0622 at 600 nm, y-bar 1 at 555 nm, z-bar 1.7826 at 445 nm.
  double best_x = 0, at_x = 0, best_y = 0, at_y = 0, best_z = 0, at_z = 0;
  for (double l = 360.0; l <= 830.0; l += 0.1) {
    const Eigen::Vector3d c = sp::cie1931Cmf(l);
    if (c.x() > best_x) best_x = c.x(), at_x = l;
    if (c.y() > best_y) best_y = c.y(), at_y = l;
    if (c.z() > best_z) best_z = c.z(), at_z = l;
  }
  EXPECT_NEAR(best_x, 1.0622, 0.01);
  EXPECT_NEAR(at_x, 600.0, 3.0);
  EXPECT_NEAR(best_y, 1.0, 0.01);
  EXPECT_NEAR(at_y, 555.0, 3.0);
  EXPECT_NEAR(best_z, 1.7826, 0.02);
  EXPECT_NEAR(at_z, 445.0, 5.0);
}

TEST(SpectralCmf, TailsFollowTheCieTable) {
  // The tails decide the colour of strongly shifted light. Relative accuracy of the tail model
  // against the CIE table (measured: within 45%, where the raw Gaussian lobes are off by up to
  // 10^2 at 780 nm), and the chromaticity of the spectral locus ends.
  struct Row {
    double nm, x, y, z;
  };
  const Row kCie[] = {{360, 0.000130, 0.0000039, 0.000606}, {380, 0.001368, 0.000039, 0.006450},
                      {720, 0.002899, 0.001047, 0.0},       {740, 0.000690, 0.000249, 0.0},
                      {760, 0.000166, 0.000060, 0.0},       {780, 0.0000419, 0.0000151, 0.0}};
  for (const Row& r : kCie) {
    const Eigen::Vector3d c = sp::cie1931Cmf(r.nm);
    if (r.nm > 700) {
      EXPECT_NEAR(c.x() / r.x, 1.0, 0.45) << r.nm;
      EXPECT_NEAR(c.y() / r.y, 1.0, 0.45) << r.nm;
      EXPECT_LT(c.z(), 1e-6);
      EXPECT_NEAR(c.x() / c.sum(), 0.7347, 0.05) << r.nm;  // red end of the locus (0.6876)
    } else {
      EXPECT_NEAR(c.z() / r.z, 1.0, 0.25) << r.nm;         // measured 0.20 at 360 nm
      EXPECT_NEAR(c.x() / c.sum(), 0.1741, 0.01) << r.nm;  // violet end of the locus
      EXPECT_NEAR(c.y() / c.sum(), 0.0050, 0.005) << r.nm;
    }
  }
  // Continuity at the joins.
  for (double l : {420.0, 665.0, 680.0}) {
    const Eigen::Vector3d a = sp::cie1931Cmf(l - 1e-7), b = sp::cie1931Cmf(l + 1e-7);
    EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-6) << l;
  }
}

TEST(SpectralCmf, EqualEnergyWhiteHasEqualXyz) {
  // The CIE table integrates to 106.866, 106.857, 106.892 nm (1 nm sums, 360-830).
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (double l = 360.0; l <= 830.0; l += 1.0) sum += sp::cie1931Cmf(l);
  EXPECT_NEAR(sum.y(), 106.857, 0.01 * 106.857);
  // Illuminant E: X = Y = Z within 1% (measured: 0.2%).
  EXPECT_NEAR(sum.x() / sum.y(), 1.0, 0.01);
  EXPECT_NEAR(sum.z() / sum.y(), 1.0, 0.01);
  // The Gauss-Legendre integrator agrees with the 1 nm sum.
  const Eigen::Vector3d gl = sp::integrateXyz([](double) { return 1.0; });
  EXPECT_NEAR(gl.x() / gl.y(), sum.x() / sum.y(), 1e-5);
  EXPECT_NEAR(gl.z() / gl.y(), sum.z() / sum.y(), 1e-5);
}

TEST(SpectralMatrix, DerivedFromPrimariesMatchesPublishedSrgb) {
  const Eigen::Matrix3d m = sp::xyzToRec709();
  Eigen::Matrix3d pub;  // IEC 61966-2-1 / Rec.709, 4 decimals
  pub << 3.2406, -1.5372, -0.4986, -0.9689, 1.8758, 0.0415, 0.0557, -0.2040, 1.0570;
  EXPECT_LT((m - pub).cwiseAbs().maxCoeff(), 5e-4);
  // D65 -> (1, 1, 1).
  const Eigen::Vector3d d65(0.3127 / 0.3290, 1.0, (1 - 0.3127 - 0.3290) / 0.3290);
  EXPECT_LT((m * d65 - Eigen::Vector3d::Ones()).cwiseAbs().maxCoeff(), 1e-12);
  // The luminance weights baked into the GLSL are the Y row of the inverse.
  const Eigen::Matrix3d inv = m.inverse();
  EXPECT_NEAR(sp::kLumaR, inv(1, 0), 1e-7);
  EXPECT_NEAR(sp::kLumaG, inv(1, 1), 1e-7);
  EXPECT_NEAR(sp::kLumaB, inv(1, 2), 1e-7);
}

// ---- Smits basis -----------------------------------------------------------------------------

TEST(SpectralBasis, PublishedValuesRoundTripRoughlyAndCorrectionIsSmall) {
  // The published basis, lit by the white, read back without the correction: every basis within
  // 0.11 of its ideal colour (measured 0.092; a mistyped sample would show up here).
  const Eigen::Matrix3d m = sp::xyzToRec709();
  const double step = (sp::kSmitsMaxNm - sp::kSmitsMinNm) / (sp::kSmitsSamples - 1);
  std::vector<double> knots;
  for (int k = 0; k < sp::kSmitsSamples; ++k) knots.push_back(sp::kSmitsMinNm + k * step);
  const Eigen::Vector3d ideal[sp::kBasisCount] = {{1, 1, 1}, {0, 1, 1}, {1, 0, 1}, {1, 1, 0},
                                                  {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  for (int b = 0; b < sp::kBasisCount; ++b) {
    const auto p = sp::publishedBasisSamples(static_cast<sp::Basis>(b));
    const auto spectrum = [&](double l) {
      if (l < sp::kSmitsMinNm || l > sp::kSmitsMaxNm) return 0.0;
      const double x = (l - sp::kSmitsMinNm) / step;
      const int i = std::min(static_cast<int>(x), sp::kSmitsSamples - 2);
      return sp::whiteIlluminant(l) * ((1 - (x - i)) * p[i] + (x - i) * p[i + 1]);
    };
    const Eigen::Vector3d rgb = m * sp::integrateXyz(spectrum, knots);
    EXPECT_LT((rgb - ideal[b]).cwiseAbs().maxCoeff(), 0.11)
        << sp::basisName(static_cast<sp::Basis>(b));
    for (int e = 0; e < 3; ++e) {
      const auto q = sp::basisSamples(static_cast<sp::Basis>(b), static_cast<sp::Extrapolation>(e));
      for (int k = 0; k < sp::kSmitsSamples; ++k) {
        EXPECT_GE(q[k], 0.0);
        EXPECT_LT(std::abs(q[k] - p[k]), 0.4);  // measured 0.355 (green at 493 nm)
      }
    }
  }
}

TEST(SpectralBasis, SmitsCoefficientsReconstructRgb) {
  const Eigen::Vector3d ideal[sp::kBasisCount] = {{1, 1, 1}, {0, 1, 1}, {1, 0, 1}, {1, 1, 0},
                                                  {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  for (const auto& cf : palette()) {
    const Eigen::Vector3d c = cf.cast<double>();
    const auto k = sp::smitsCoefficients(c);
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int nonzero = 0;
    for (int i = 0; i < sp::kBasisCount; ++i) {
      EXPECT_GE(k[i], 0.0);
      sum += k[i] * ideal[i];
      nonzero += k[i] != 0.0;
    }
    EXPECT_LE(nonzero, 3);
    EXPECT_LT((sum - c).cwiseAbs().maxCoeff(), 1e-12);
  }
}

// ---- Round trip --------------------------------------------------------------------------------

TEST(SpectralShift, RoundTripAtUnityRatio) {
  double worst = 0.0;
  for (const auto& c : palette()) {
    for (bool searchlight : {false, true}) {
      for (int e = 0; e < 3; ++e) {
        sp::Options o{.searchlight = searchlight,
                      .extrapolation = static_cast<sp::Extrapolation>(e)};
        const Eigen::Vector3f r = sp::shiftRgb(c, 1.0, o);
        worst = std::max(worst, relErr(r, c));
      }
    }
  }
  // Measured 6e-7 (the exact basis correction leaves float rounding and integration error).
  EXPECT_LT(worst, 5e-6);
  // White exactly, to float rounding.
  const Eigen::Vector3f w = sp::shiftRgb(Eigen::Vector3f::Ones(), 1.0);
  EXPECT_LT((w - Eigen::Vector3f::Ones()).cwiseAbs().maxCoeff(), 2e-7f);
}

// ---- The exponents -----------------------------------------------------------------------------

TEST(SpectralShift, BolometricRadianceScalesAsRatioToTheFourth) {
  // With zero extrapolation the source spectrum lives in [380, 720] nm, the observed one in
  // [380/D, 720/D]: integrating the whole observed spectrum gives exactly D^4 (D^0 without the
  // searchlight) times the source integral.
  for (const auto& cf : {Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(0.62, 0.40, 0.29),
                         Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(3.0, 0.5, 0.0)}) {
    sp::Options o{.extrapolation = sp::Extrapolation::kZero};
    const double src =
        integrateKnots([&](double l) { return sp::sourceRadiance(cf, l, o.extrapolation); }, 1.0);
    ASSERT_GT(src, 0.0);
    for (double d : {1.0 / 50, 0.1, 0.5, 1.0, 1.7, 2.0, 10.0, 50.0}) {
      o.searchlight = true;
      const double on =
          integrateKnots([&](double l) { return sp::observedRadiance(cf, l, d, o); }, d);
      EXPECT_NEAR(on / (src * std::pow(d, 4)), 1.0, 1e-9) << "D = " << d;
      o.searchlight = false;
      const double off =
          integrateKnots([&](double l) { return sp::observedRadiance(cf, l, d, o); }, d);
      EXPECT_NEAR(off / src, 1.0, 1e-9) << "D = " << d;
    }
  }
}

TEST(SpectralShift, PerWavelengthPowerFiveMapsBlackbodyToHotterBlackbody) {
  // D^5 B_lambda(D lambda, T) = B_lambda(lambda, D T): only the power 5 keeps a blackbody a
  // blackbody. Outside the Smits range the flat-reflectance grey is R_edge x blackbody, so
  // observedRadiance / B(lambda, D T) must be constant there.
  for (double d : {0.3, 2.0, 7.0, 45.0}) {
    const double t = sp::kWhiteTemperatureK * d;
    const auto q = [&](double l) {
      return sp::observedRadiance(Eigen::Vector3d(1, 1, 1), l, d, {}) / sp::planckNormalised(l, t);
    };
    // Points in the extrapolated region on the long side: lambda > 720/D (source > 720 nm).
    const double a = 730.0 / d, b = 2000.0 / d;
    const double ref = q(a);
    ASSERT_GT(ref, 0.0);
    for (double l = a; l <= b; l *= 1.1) EXPECT_NEAR(q(l) / ref, 1.0, 1e-12) << d << " " << l;
  }
  // The same identity for planckNormalised directly.
  for (double d : {0.1, 3.0}) {
    const double r0 = std::pow(d, 5) * sp::planckNormalised(500.0 * d, 5000.0) /
                      sp::planckNormalised(500.0, 5000.0 * d);
    for (double l : {300.0, 600.0, 1200.0}) {
      const double r = std::pow(d, 5) * sp::planckNormalised(l * d, 5000.0) /
                       sp::planckNormalised(l, 5000.0 * d);
      EXPECT_NEAR(r / r0, 1.0, 1e-12);
    }
  }
}

TEST(SpectralShift, SearchlightIsRatioToTheFourth) {
  for (const auto& c : palette()) {
    for (double d : {0.05, 0.4, 1.3, 6.0, 40.0}) {
      const Eigen::Vector3f on = sp::shiftRgb(c, d, {.searchlight = true});
      const Eigen::Vector3f off = sp::shiftRgb(c, d, {.searchlight = false});
      const float g = static_cast<float>(std::pow(d, 4));
      if (off.maxCoeff() > 1e-30f) {
        EXPECT_LT(relErr(on, off * g), 1e-5) << d;
      }
    }
  }
}

TEST(SpectralShift, ExactIntegrationAgreesWithDenseQuadrature) {
  // shiftRgbLinear (hat-function path) against observedRadiance integrated on 0.5 nm panels.
  const Eigen::Matrix3d m = sp::xyzToRec709();
  for (int e = 0; e < 3; ++e) {
    const sp::Options o{.searchlight = false, .extrapolation = static_cast<sp::Extrapolation>(e)};
    for (const auto& cf :
         {Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0.1, 0.7, 0.3)}) {
      for (double d : {0.05, 0.3, 0.654, 0.9, 1.0, 1.3, 1.767, 2.5, 7.0, 50.0}) {
        std::vector<double> cuts;  // 0.5 nm panels, and the Smits knots (kZero jumps there)
        for (double l = 360.0; l <= 830.0; l += 0.5) cuts.push_back(l);
        for (int k = 0; k < sp::kSmitsSamples; ++k)
          cuts.push_back((sp::kSmitsMinNm +
                          k * (sp::kSmitsMaxNm - sp::kSmitsMinNm) / (sp::kSmitsSamples - 1)) /
                         d);
        const Eigen::Vector3d a = sp::shiftRgbLinear(cf, d, o);
        const Eigen::Vector3d b =
            m * sp::integrateXyz([&](double l) { return sp::observedRadiance(cf, l, d, o); }, cuts);
        if (b.cwiseAbs().maxCoeff() < 1e-200) continue;
        EXPECT_LT((a - b).cwiseAbs().maxCoeff() / b.cwiseAbs().maxCoeff(), 1e-5)
            << "D = " << d << " mode " << e;
      }
    }
  }
}

// ---- Direction of the shift
// ----------------------------------------------------------------------

TEST(SpectralShift, BlueshiftMovesGreyTowardBlueRedshiftTowardRed) {
  // Chromaticity before gamut mapping (strongly shifted greys leave the Rec.709 gamut). Ranges:
  // flat reflectance follows the Planckian locus (monotone down to ~1000 K, D = 0.15); zero
  // extrapolation leaves only the far tails of the window lit beyond D = 1.3 and below 0.6;
  // flat radiance tends to the flat continuum (illuminant E) beyond D = 1.2 and below 0.8.
  const double lo[3] = {0.6, 0.15, 0.8}, hi[3] = {1.3, 50.0, 1.2};
  for (int e = 0; e < 3; ++e) {
    const sp::Options o{.searchlight = false, .extrapolation = static_cast<sp::Extrapolation>(e)};
    const Eigen::Vector3d grey(0.5, 0.5, 0.5);
    Eigen::Vector2d prev = sp::chromaticity(sp::shiftRgbLinear(grey, 1.0, o));
    EXPECT_NEAR(prev.x(), 0.3127, 1e-5);
    EXPECT_NEAR(prev.y(), 0.3290, 1e-5);
    for (double d = 1.05; d <= hi[e]; d *= 1.05) {
      const Eigen::Vector3d c = sp::shiftRgbLinear(grey, d, o);
      const Eigen::Vector2d xy = sp::chromaticity(c);
      EXPECT_LT(xy.x(), prev.x()) << "D = " << d << " mode " << e;
      EXPECT_LT(xy.y(), prev.y()) << "D = " << d << " mode " << e;
      EXPECT_GT(c.z(), c.x());
      prev = xy;
    }
    prev = sp::chromaticity(sp::shiftRgbLinear(grey, 1.0, o));
    for (double d = 1.0 / 1.05; d >= lo[e]; d /= 1.05) {
      const Eigen::Vector3d c = sp::shiftRgbLinear(grey, d, o);
      const Eigen::Vector2d xy = sp::chromaticity(c);
      EXPECT_GT(xy.x(), prev.x()) << "D = " << d << " mode " << e;
      EXPECT_GT(c.x(), c.z());
      prev = xy;
    }
  }
  // Flat radiance: far shifts see the flat continuum, i.e. illuminant E (x = y = 1/3).
  for (double d : {1.0 / 50, 50.0}) {
    const Eigen::Vector2d xy = sp::chromaticity(sp::shiftRgbLinear(
        Eigen::Vector3d(1, 1, 1), d, {.extrapolation = sp::Extrapolation::kFlatRadiance}));
    EXPECT_NEAR(xy.x(), 1.0 / 3, 0.005) << d;
    EXPECT_NEAR(xy.y(), 1.0 / 3, 0.005) << d;
  }
}

TEST(SpectralShift, ShiftedGreyFollowsThePlanckianLocus) {
  // With flat-reflectance extrapolation a grey is R x (6504 K blackbody), R flat outside
  // [380, 720] nm and within 0.046 of flat inside, so its shift by D is the blackbody at
  // D x 6504 K exactly for D > 2 or D < 0.46 and close to it in between.
  const Eigen::Matrix3d m = sp::xyzToRec709();
  double worst = 0.0;
  for (double d : {0.1, 0.25, 0.5, 0.7, 0.9, 1.0, 1.1, 1.5, 2.0, 4.0, 20.0, 50.0}) {
    const Eigen::Vector2d xy =
        sp::chromaticity(sp::shiftRgbLinear(Eigen::Vector3d::Ones(), d, {.searchlight = false}));
    const Eigen::Vector3d bb = m * sp::integrateXyz([&](double l) {
                                 return sp::planckNormalised(l, d * sp::kWhiteTemperatureK);
                               });
    const Eigen::Vector2d xy_bb = sp::chromaticity(bb);
    worst = std::max(worst, (xy - xy_bb).cwiseAbs().maxCoeff());
  }
  // Measured 0.0054 at D = 1 (D65 against the 6504 K Planckian), 1e-5 for D >= 2, D <= 0.46.
  EXPECT_LT(worst, 0.01);
}

// ---- Homogeneity, identity, robustness -------------------------------------------------------

TEST(SpectralShift, ScalingInvariance) {
  auto table = sp::ShiftTable::build({.size = 513});
  ASSERT_TRUE(table.has_value());
  for (const auto& c : palette()) {
    for (double d : {0.03, 0.5, 1.0, 1.9, 12.0}) {
      const Eigen::Vector3f base = sp::shiftRgb(c, d);
      const Eigen::Vector3f tbase = table->evaluate(c, d);
      for (float k : {1e-6f, 0.37f, 3.7f, 1e4f}) {
        // (Away from float denormals.)
        if (k * base.maxCoeff() > 1e-30f && base.maxCoeff() > 1e-30f) {
          EXPECT_LT(relErr(sp::shiftRgb(k * c, d), k * base), 1e-5);
        }
        if (k * tbase.maxCoeff() > 1e-30f && tbase.maxCoeff() > 1e-30f) {
          EXPECT_LT(relErr(table->evaluate(k * c, d), k * tbase), 1e-5);
        }
      }
    }
  }
}

TEST(SpectralShift, SearchlightOffColourOffIsIdentity) {
  auto table = sp::ShiftTable::build({.size = 65});
  ASSERT_TRUE(table.has_value());
  const sp::Options off{.searchlight = false, .colour_shift = false};
  for (const auto& c : palette()) {
    for (double d : {0.02, 0.7, 1.0, 3.0, 50.0}) {
      EXPECT_EQ(sp::shiftRgb(c, d, off), c);
      EXPECT_EQ(table->evaluate(c, d, off), c);
      // Colour off, searchlight on: D^4 times the colour.
      const Eigen::Vector3f g = sp::shiftRgb(c, d, {.colour_shift = false});
      EXPECT_LT(relErr(g, c * static_cast<float>(std::pow(d, 4))), 1e-6);
    }
  }
}

TEST(SpectralShift, FiniteAndNonNegativeEverywhere) {
  auto table = sp::ShiftTable::build({.size = 257});
  ASSERT_TRUE(table.has_value());
  const float inf = std::numeric_limits<float>::infinity();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::vector<Eigen::Vector3f> inputs = palette();
  for (const Eigen::Vector3f& x :
       {Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(1e6f, 1e6f, 1e6f), Eigen::Vector3f(1e6f, 0, 3),
        Eigen::Vector3f(1e-30f, 1e-30f, 1e-30f), Eigen::Vector3f(1e-38f, 0, 2e-38f),
        Eigen::Vector3f(FLT_MAX, 1, 0), Eigen::Vector3f(-1, 0.5f, 2), Eigen::Vector3f(nan, 1, 1),
        Eigen::Vector3f(inf, 1, 0)})
    inputs.push_back(x);
  int checked = 0;
  for (int e = 0; e < 3; ++e) {
    for (int flags = 0; flags < 4; ++flags) {
      for (int g = 0; g < 2; ++g) {
        const sp::Options o{.searchlight = (flags & 1) != 0,
                            .colour_shift = (flags & 2) != 0,
                            .extrapolation = static_cast<sp::Extrapolation>(e),
                            .gamut = static_cast<sp::GamutMap>(g)};
        for (int i = 0; i <= 40; ++i) {
          const double d = std::exp(std::log(1.0 / 50) + i * (2 * std::log(50.0)) / 40);
          for (const auto& c : inputs) {
            const Eigen::Vector3f r = sp::shiftRgb(c, d, o);
            ASSERT_TRUE(finiteNonNegative(r))
                << c.transpose() << " D=" << d << " -> " << r.transpose();
            ++checked;
            if (!std::isfinite(c.maxCoeff()) || c.maxCoeff() > 1e7f || e != 1) continue;
            const Eigen::Vector3f t = table->evaluate(c, d, o);
            ASSERT_TRUE(finiteNonNegative(t))
                << c.transpose() << " D=" << d << " -> " << t.transpose();
          }
        }
      }
    }
  }
  EXPECT_GT(checked, 10000);
  // Degenerate ratios give black.
  for (double d : {0.0, -1.0, std::nan(""), std::numeric_limits<double>::infinity()})
    EXPECT_EQ(sp::shiftRgb(Eigen::Vector3f::Ones(), d), Eigen::Vector3f::Zero());
  // Ratios far outside [1/50, 50] stay finite too.
  for (double d : {1e-9, 1e-3, 1e3, 1e9})
    EXPECT_TRUE(finiteNonNegative(sp::shiftRgb(Eigen::Vector3f(1, 2, 3), d)));
}

// ---- The table ---------------------------------------------------------------------------------

TEST(SpectralTable, LayoutAndNodesMatchTheExactBasis) {
  auto table = sp::ShiftTable::build({.size = 129});
  ASSERT_TRUE(table.has_value());
  const int n = table->size();
  ASSERT_EQ(table->texels().size(), static_cast<std::size_t>(4 * n * sp::kBasisCount));
  for (int j : {0, 17, 64, 100, n - 1}) {
    const auto v = sp::shiftedBasisRgb(table->ratioAt(j), sp::Extrapolation::kFlatReflectance);
    for (int i = 0; i < sp::kBasisCount; ++i) {
      const Eigen::Vector3f b = table->basisRgb(static_cast<sp::Basis>(i), j);
      const Eigen::Vector3f ref = v.col(i).cast<float>();
      // ln s is a float: relative precision |ln s| x 6e-8 (values near 1e-20 at j = 17).
      EXPECT_LT((b - ref).cwiseAbs().maxCoeff(), 1e-5f * ref.cwiseAbs().maxCoeff() + 1e-37f);
      // Row i starts at 4 * n * i; alpha holds ln of the row's scale, rgb's largest |channel| is
      // 1 (0 where the basis colour is exactly black).
      const float* t = &table->texels()[4 * (static_cast<std::size_t>(i) * n + j)];
      const float big = std::max({std::abs(t[0]), std::abs(t[1]), std::abs(t[2])});
      EXPECT_TRUE(big == 1.0f || (big == 0.0f && ref.cwiseAbs().maxCoeff() == 0.0f))
          << big << " " << ref.transpose();
    }
  }
  // D = 1 is the middle node: the table reproduces the colour there.
  EXPECT_NEAR(table->ratioAt(64), 1.0, 1e-6);
  for (const auto& c : palette())
    EXPECT_LT(relErr(table->evaluate(c, 1.0, {.searchlight = false}), c), 2e-6);
  EXPECT_FALSE(sp::ShiftTable::build({.size = 1}).has_value());
  EXPECT_FALSE(sp::ShiftTable::build({.ratio_min = 2.0, .ratio_max = 1.0}).has_value());
  EXPECT_FALSE(sp::ShiftTable::build({.ratio_min = 0.0}).has_value());
}

TEST(SpectralTable, DefaultTableWithinBudget) {
  auto table = sp::ShiftTable::build();
  ASSERT_TRUE(table.has_value());
  ASSERT_EQ(table->size(), 6145);
  // Greys, primaries, sky, foliage, skin (the full palette: relcam_spectral_figure --report).
  const std::vector<Eigen::Vector3f> colours = {{1, 1, 1},
                                                {0.18f, 0.18f, 0.18f},
                                                {1, 0, 0},
                                                {0, 1, 0},
                                                {0, 0, 1},
                                                {0.242f, 0.617f, 0.831f},
                                                {0.09f, 0.15f, 0.03f},
                                                {0.62f, 0.40f, 0.29f}};
  // The midpoint of every interval and every node, D in [1/50, 50], searchlight on; the error
  // is relative to the exact value with a floor of 1e-5 of the input (times D^4).
  const sp::TableError err = table->maxError(colours, 1, {}, 1e-5);
  EXPECT_LT(err.max_error, sp::kTableErrorBudget)
      << "at D = " << err.at_ratio << ", colour " << err.at_colour;
  EXPECT_GT(err.probes, 90000);
  // Without the searchlight the same table serves (the factor is applied analytically).
  const std::vector<Eigen::Vector3f> few = {colours[2], colours[3]};
  const sp::TableError off = table->maxError(few, 1, {.searchlight = false}, 1e-5);
  EXPECT_LT(off.max_error, sp::kTableErrorBudget) << "at D = " << off.at_ratio;
  // Clamp gamut mapping too.
  const sp::TableError clamp = table->maxError(few, 1, {.gamut = sp::GamutMap::kClamp}, 1e-5);
  EXPECT_LT(clamp.max_error, sp::kTableErrorBudget) << "at D = " << clamp.at_ratio;
}

TEST(SpectralTable, OtherExtrapolationsWithinTheirBudgets) {
  const std::vector<Eigen::Vector3f> colours = {{1, 1, 1}, {1, 0, 0}, {0, 1, 0}};
  auto radiance = sp::ShiftTable::build({.extrapolation = sp::Extrapolation::kFlatRadiance});
  ASSERT_TRUE(radiance.has_value());
  EXPECT_LT(radiance->maxError(colours, 1, {}, 1e-5).max_error, sp::kTableErrorBudget);
  // Zero extrapolation cuts the spectrum off at D = 2 and D = 380/830: near those ratios the
  // table is only good to about 1% (measured 0.0088; docs/colour.md).
  auto zero = sp::ShiftTable::build({.extrapolation = sp::Extrapolation::kZero});
  ASSERT_TRUE(zero.has_value());
  EXPECT_LT(zero->maxError(colours, 1, {}, 1e-5).max_error, 0.02);
}

// ---- GLSL
// ----------------------------------------------------------------------------------------

TEST(SpectralGlsl, SourceDeclaresTheDocumentedFunction) {
  const std::string src(sp::kShiftGlsl);
  EXPECT_NE(src.find("vec3 relcamShiftRgb(sampler2D table, vec2 ln_ratio_range, vec3 rgb, "
                     "float ratio,\n                    bool searchlight, bool colour_shift, "
                     "bool desaturate)"),
            std::string::npos);
  EXPECT_NE(src.find("texelFetch"), std::string::npos);
  EXPECT_EQ(src.find("#version"), std::string::npos);  // the caller's shader sets it
  // The luminance weights are the C++ constants.
  EXPECT_NE(src.find("vec3(0.21263901, 0.71516868, 0.07219232)"), std::string::npos);
  EXPECT_EQ(sp::kLumaR, 0.21263901f);
  EXPECT_EQ(sp::kLumaG, 0.71516868f);
  EXPECT_EQ(sp::kLumaB, 0.07219232f);
  // Balanced braces and parentheses.
  int braces = 0, parens = 0;
  for (char c : src) {
    braces += (c == '{') - (c == '}');
    parens += (c == '(') - (c == ')');
    ASSERT_GE(braces, 0);
  }
  EXPECT_EQ(braces, 0);
  EXPECT_EQ(parens, 0);
}
