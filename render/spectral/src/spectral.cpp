#include "relcam/spectral/spectral.h"

#include <Eigen/LU>
#include <algorithm>
#include <cfloat>
#include <cmath>
#include <limits>

namespace relcam::spectral {

namespace {

// Smits (1999), "An RGB-to-spectrum conversion for reflectances", J. Graphics Tools 4(4):
// the seven basis spectra at 10 wavelengths equally spaced over [380, 720] nm.
constexpr double kSmitsBasis[kBasisCount][kSmitsSamples] = {
    // white
    {1.0000, 1.0000, 0.9999, 0.9993, 0.9992, 0.9998, 1.0000, 1.0000, 1.0000, 1.0000},
    // cyan
    {0.9710, 0.9426, 1.0007, 1.0007, 1.0007, 1.0007, 0.1564, 0.0000, 0.0000, 0.0000},
    // magenta
    {1.0000, 1.0000, 0.9685, 0.2229, 0.0000, 0.0458, 0.8369, 1.0000, 1.0000, 0.9959},
    // yellow
    {0.0001, 0.0000, 0.1088, 0.6651, 1.0000, 1.0000, 0.9996, 0.9586, 0.9685, 0.9840},
    // red
    {0.1012, 0.0515, 0.0000, 0.0000, 0.0000, 0.0000, 0.8325, 1.0149, 1.0149, 1.0149},
    // green
    {0.0000, 0.0000, 0.0273, 0.7937, 1.0000, 0.9418, 0.1719, 0.0000, 0.0000, 0.0025},
    // blue
    {1.0000, 1.0000, 0.8916, 0.3323, 0.0000, 0.0000, 0.0003, 0.0369, 0.0483, 0.0496},
};

constexpr double kSmitsStepNm = (kSmitsMaxNm - kSmitsMinNm) / (kSmitsSamples - 1);

// Wyman, Sloan, Shirley (2013), "Simple analytic approximations to the CIE XYZ color matching
// functions", JCGT 2(2), the multi-lobe fit: sums of piecewise Gaussians
// a exp(-((lambda - mu)/sigma)^2 / 2) with sigma = sigma_lo below mu and sigma_hi above.
struct Lobe {
  double a, mu, sigma_lo, sigma_hi;
};
constexpr Lobe kXLobes[] = {
    {1.056, 599.8, 37.9, 31.0}, {0.362, 442.0, 16.0, 26.7}, {-0.065, 501.1, 20.4, 26.2}};
constexpr Lobe kYLobes[] = {{0.821, 568.8, 46.9, 40.5}, {0.286, 530.9, 16.3, 31.1}};
constexpr Lobe kZLobes[] = {{1.217, 437.0, 11.8, 36.0}, {0.681, 459.0, 26.0, 13.8}};
double lobe(const Lobe& l, double lambda) {
  const double t = (lambda - l.mu) / (lambda < l.mu ? l.sigma_lo : l.sigma_hi);
  const double q = 0.5 * t * t;
  return q > 80.0 ? 0.0 : l.a * std::exp(-q);  // e^-80 = 2e-35: below any use
}

template <std::size_t N>
double lobes(const Lobe (&ls)[N], double lambda) {
  double s = 0.0;
  for (const Lobe& l : ls) s += lobe(l, lambda);
  return s;
}

// Tails (cie1931Cmf). The long-side joins are where the lobe sums' log-slopes equal the tail
// slope: 665 nm for x-bar ((665 - 599.8)/31^2 = 0.068), 680 nm for y-bar.
constexpr double kLongTailSlope = 0.068;  // /nm: CIE 1931 x-bar and y-bar from 650 to 780 nm
constexpr double kLongTailXNm = 599.8 + kLongTailSlope * 31.0 * 31.0;
constexpr double kLongTailYNm = 568.8 + kLongTailSlope * 40.5 * 40.5;
constexpr double kShortTailNm = 420.0;
struct Tails {
  double long_x, long_y;    // lobe sums at the long-side joins
  double short_x, short_y;  // x-bar/z-bar and y-bar/z-bar at 420 nm
  double white_expm1_560;   // expm1(c2 / (560 nm * 6504 K)) of the white's normalisation
};
// Function-local static: safe to use from other translation units' static initialisers.
const Tails& tails() {
  static const Tails t = {lobes(kXLobes, kLongTailXNm), lobes(kYLobes, kLongTailYNm),
                          lobes(kXLobes, kShortTailNm) / lobes(kZLobes, kShortTailNm),
                          lobes(kYLobes, kShortTailNm) / lobes(kZLobes, kShortTailNm),
                          std::expm1(kC2NmK / (560.0 * kWhiteTemperatureK))};
  return t;
}

// Kinks of the CMFs (lobe centres, tail joins): integration panels end there.
constexpr double kLobeCentres[] = {599.8, 442.0, 501.1, 568.8,        530.9,
                                   437.0, 459.0, 420.0, kLongTailXNm, kLongTailYNm};

// 5-point Gauss-Legendre on [-1, 1].
constexpr double kGlNodes[5] = {-0.9061798459386640, -0.5384693101056831, 0.0, 0.5384693101056831,
                                0.9061798459386640};
constexpr double kGlWeights[5] = {0.2369268850561891, 0.4786286704993665, 0.5688888888888889,
                                  0.4786286704993665, 0.2369268850561891};
constexpr double kMaxPanelNm = 8.0;

// Integrates K spectra at once: returns XYZ (unnormalised) as columns.
template <int K, class F>
Eigen::Matrix<double, 3, K> integrateMany(const F& spectra, std::span<const double> extra) {
  std::vector<double> cuts = {kLambdaMinNm, kLambdaMaxNm};
  for (double c : kLobeCentres) cuts.push_back(c);
  for (double c : extra)
    if (c > kLambdaMinNm && c < kLambdaMaxNm) cuts.push_back(c);
  std::sort(cuts.begin(), cuts.end());
  Eigen::Matrix<double, 3, K> acc = Eigen::Matrix<double, 3, K>::Zero();
  for (std::size_t s = 0; s + 1 < cuts.size(); ++s) {
    const double a = cuts[s], b = cuts[s + 1];
    if (!(b > a)) continue;
    const int panels = static_cast<int>(std::ceil((b - a) / kMaxPanelNm));
    const double h = (b - a) / panels;
    for (int p = 0; p < panels; ++p) {
      const double mid = a + (p + 0.5) * h, half = 0.5 * h;
      for (int q = 0; q < 5; ++q) {
        const double lambda = mid + half * kGlNodes[q];
        const Eigen::Matrix<double, K, 1> v = spectra(lambda);
        acc.noalias() += (half * kGlWeights[q]) * cie1931Cmf(lambda) * v.transpose();
      }
    }
  }
  return acc;
}

double whiteNormalisation() {
  static const double k = [] {
    const auto xyz = integrateMany<1>(
        [](double l) { return Eigen::Matrix<double, 1, 1>(whiteIlluminant(l)); }, {});
    return 1.0 / xyz(1, 0);
  }();
  return k;
}

// Knots of the Smits spectra in observed wavelength for ratio D.
std::array<double, kSmitsSamples> observedKnots(double ratio) {
  std::array<double, kSmitsSamples> k{};
  for (int i = 0; i < kSmitsSamples; ++i) k[i] = (kSmitsMinNm + i * kSmitsStepNm) / ratio;
  return k;
}

using Hats = Eigen::Matrix<double, kSmitsSamples, 1>;
using BasisTable = Eigen::Matrix<double, kSmitsSamples, kBasisCount>;  // column = one basis
using HatRgb = Eigen::Matrix<double, 3, kSmitsSamples>;

// Source radiance of the 10 linear-interpolation hat functions of Smits' grid at source
// wavelength `lambda`, lit by the white and extended by `e`. Every spectrum of the model is
// hatRadiance . samples, so everything below is linear in the samples.
Hats hatRadiance(double lambda, Extrapolation e) {
  Hats h = Hats::Zero();
  if (lambda < kSmitsMinNm || lambda > kSmitsMaxNm) {
    const bool below = lambda < kSmitsMinNm;
    const int edge = below ? 0 : kSmitsSamples - 1;
    switch (e) {
      case Extrapolation::kZero: break;
      case Extrapolation::kFlatReflectance: h(edge) = whiteIlluminant(lambda); break;
      case Extrapolation::kFlatRadiance:
        h(edge) = whiteIlluminant(below ? kSmitsMinNm : kSmitsMaxNm);
        break;
    }
    return h;
  }
  const double x = (lambda - kSmitsMinNm) / kSmitsStepNm;
  const int i0 = std::min(static_cast<int>(x), kSmitsSamples - 2);
  const double f = x - i0, w = whiteIlluminant(lambda);
  h(i0) = (1.0 - f) * w;
  h(i0 + 1) = f * w;
  return h;
}

// Linear Rec.709 of the 10 hats shifted by `ratio`, colour only (D I_src(D lambda)).
HatRgb shiftedHatRgb(double ratio, Extrapolation e) {
  static const Eigen::Matrix3d kM = xyzToRec709();
  const auto xyz = integrateMany<kSmitsSamples>(
      [e, ratio](double l) { return Hats(ratio * hatRadiance(l * ratio, e)); },
      observedKnots(ratio));
  return whiteNormalisation() * kM * xyz;
}

// Smits' published basis, corrected at init so that each unshifted basis spectrum gives its
// ideal RGB exactly: the smallest change Delta (weighted by 1/(b + 0.02), so near-zero samples
// barely move) with A (b + Delta) = ideal, A the hats' RGB at D = 1; samples that would turn
// negative are fixed at 0 and the rest re-solved (active set).
BasisTable fitBasis(Extrapolation e) {
  const HatRgb a = shiftedHatRgb(1.0, e);
  Eigen::Matrix<double, 3, kBasisCount> ideal;
  ideal << 1, 0, 1, 1, 1, 0, 0,  // r
      1, 1, 0, 1, 0, 1, 0,       // g
      1, 1, 1, 0, 0, 0, 1;       // b
  BasisTable out;
  for (int i = 0; i < kBasisCount; ++i) {
    Hats b0;
    for (int k = 0; k < kSmitsSamples; ++k) b0(k) = kSmitsBasis[i][k];
    std::array<bool, kSmitsSamples> fixed{};
    Hats b = b0;
    for (int iter = 0; iter < kSmitsSamples; ++iter) {
      Hats w;
      for (int k = 0; k < kSmitsSamples; ++k) {
        w(k) = fixed[k] ? 0.0 : b0(k) + 0.2;
        b(k) = fixed[k] ? 0.0 : b0(k);
      }
      const Eigen::Vector3d r = ideal.col(i) - a * b;
      const Eigen::Matrix3d g = a * w.asDiagonal() * a.transpose();
      b += w.asDiagonal() * a.transpose() * g.fullPivLu().solve(r);
      bool changed = false;
      for (int k = 0; k < kSmitsSamples; ++k) {
        if (!fixed[k] && b(k) < 0.0) {
          fixed[k] = true;
          changed = true;
        }
      }
      if (!changed) break;
    }
    out.col(i) = b.cwiseMax(0.0);
  }
  return out;
}

const BasisTable& basisTable(Extrapolation e) {
  static const std::array<BasisTable, 3> kTables = {fitBasis(Extrapolation::kZero),
                                                    fitBasis(Extrapolation::kFlatReflectance),
                                                    fitBasis(Extrapolation::kFlatRadiance)};
  return kTables[static_cast<int>(e)];
}

Hats samplesOf(const Eigen::Vector3d& rgb, Extrapolation e) {
  const auto c = smitsCoefficients(rgb);
  return basisTable(e) * Eigen::Map<const Eigen::Matrix<double, kBasisCount, 1>>(c.data());
}

constexpr double kMinRatio = 1e-12, kMaxRatio = 1e12;

double sanitise(double v) {
  if (!(v > 0.0)) return 0.0;  // negative, zero and NaN
  return std::min(v, static_cast<double>(FLT_MAX));
}

// c * exp(ln_gain), never NaN, clamped to FLT_MAX.
double scaled(double c, double ln_gain) {
  if (!(c > 0.0)) return 0.0;
  if (ln_gain == 0.0) return std::min(c, static_cast<double>(FLT_MAX));
  return std::min(std::exp(std::log(c) + ln_gain), static_cast<double>(FLT_MAX));
}

}  // namespace

std::string_view extrapolationName(Extrapolation e) {
  switch (e) {
    case Extrapolation::kZero: return "zero";
    case Extrapolation::kFlatReflectance: return "flat-reflectance";
    case Extrapolation::kFlatRadiance: return "flat-radiance";
  }
  return "?";
}

std::string_view basisName(Basis b) {
  static constexpr std::string_view kNames[kBasisCount] = {"white", "cyan",  "magenta", "yellow",
                                                           "red",   "green", "blue"};
  return kNames[static_cast<int>(b)];
}

Eigen::Vector3d cie1931Cmf(double lambda_nm) {
  // The Gaussian lobes fall too fast (x-bar) or too slowly (y-bar) in the tails, which decide
  // the colour of strongly shifted light. Long side: beyond the wavelength where a lobe sum's
  // log-slope reaches the CIE table's 0.068 /nm (x-bar from 665 nm, y-bar from 680 nm), continue
  // it exponentially with that slope (value and slope continuous). Short side: below 420 nm
  // x-bar and y-bar follow z-bar in their ratios at 420 nm (the spectral locus is nearly a point
  // there).
  const double l = lambda_nm;
  if (l < kShortTailNm) {
    const double z = lobes(kZLobes, l);
    return {tails().short_x * z, tails().short_y * z, z};
  }
  const double x = l > kLongTailXNm
                       ? tails().long_x * std::exp(-kLongTailSlope * (l - kLongTailXNm))
                       : lobes(kXLobes, l);
  const double y = l > kLongTailYNm
                       ? tails().long_y * std::exp(-kLongTailSlope * (l - kLongTailYNm))
                       : lobes(kYLobes, l);
  return {x, y, lobes(kZLobes, l)};
}

Eigen::Matrix3d xyzToRec709() {
  // Columns of RGB -> XYZ are the primaries' XYZ (Y = 1) scaled so that (1, 1, 1) -> D65.
  const auto xyz = [](double x, double y) { return Eigen::Vector3d(x / y, 1.0, (1 - x - y) / y); };
  Eigen::Matrix3d p;
  p.col(0) = xyz(0.64, 0.33);
  p.col(1) = xyz(0.30, 0.60);
  p.col(2) = xyz(0.15, 0.06);
  const Eigen::Vector3d s = p.inverse() * xyz(0.3127, 0.3290);
  const Eigen::Matrix3d rgb_to_xyz = p * s.asDiagonal();
  return rgb_to_xyz.inverse();
}

std::array<double, kBasisCount> smitsCoefficients(const Eigen::Vector3d& rgb) {
  const double r = sanitise(rgb.x()), g = sanitise(rgb.y()), b = sanitise(rgb.z());
  std::array<double, kBasisCount> c{};
  auto at = [&c](Basis basis) -> double& { return c[static_cast<int>(basis)]; };
  if (r <= g && r <= b) {
    at(Basis::kWhite) = r;
    if (g <= b) {
      at(Basis::kCyan) = g - r;
      at(Basis::kBlue) = b - g;
    } else {
      at(Basis::kCyan) = b - r;
      at(Basis::kGreen) = g - b;
    }
  } else if (g <= r && g <= b) {
    at(Basis::kWhite) = g;
    if (r <= b) {
      at(Basis::kMagenta) = r - g;
      at(Basis::kBlue) = b - r;
    } else {
      at(Basis::kMagenta) = b - g;
      at(Basis::kRed) = r - b;
    }
  } else {
    at(Basis::kWhite) = b;
    if (r <= g) {
      at(Basis::kYellow) = r - b;
      at(Basis::kGreen) = g - r;
    } else {
      at(Basis::kYellow) = g - b;
      at(Basis::kRed) = r - g;
    }
  }
  return c;
}

std::array<double, kSmitsSamples> publishedBasisSamples(Basis b) {
  std::array<double, kSmitsSamples> out{};
  for (int k = 0; k < kSmitsSamples; ++k) out[k] = kSmitsBasis[static_cast<int>(b)][k];
  return out;
}

std::array<double, kSmitsSamples> basisSamples(Basis b, Extrapolation e) {
  std::array<double, kSmitsSamples> out{};
  for (int k = 0; k < kSmitsSamples; ++k) out[k] = basisTable(e)(k, static_cast<int>(b));
  return out;
}

double basisReflectance(Basis b, double lambda_nm, Extrapolation e) {
  if (e == Extrapolation::kZero && (lambda_nm < kSmitsMinNm || lambda_nm > kSmitsMaxNm)) return 0.0;
  const double lc = std::clamp(lambda_nm, kSmitsMinNm, kSmitsMaxNm);
  const double x = (lc - kSmitsMinNm) / kSmitsStepNm;
  const int i0 = std::min(static_cast<int>(x), kSmitsSamples - 2);
  const double f = x - i0;
  const auto& t = basisTable(e);
  const int bi = static_cast<int>(b);
  return (1.0 - f) * t(i0, bi) + f * t(i0 + 1, bi);
}

double planckNormalised(double lambda_nm, double temperature_k) {
  if (!(lambda_nm > 0.0) || !(temperature_k > 0.0)) return 0.0;
  const double x = kC2NmK / (lambda_nm * temperature_k);
  if (x > 700.0) return 0.0;  // Wien tail below 1e-300: avoids inf * 0
  const double q = 560.0 / lambda_nm;
  const double n560 = temperature_k == kWhiteTemperatureK
                          ? tails().white_expm1_560
                          : std::expm1(kC2NmK / (560.0 * temperature_k));
  return q * q * q * q * q * n560 / std::expm1(x);
}

double whiteIlluminant(double lambda_nm) { return planckNormalised(lambda_nm, kWhiteTemperatureK); }

double sourceRadiance(const Eigen::Vector3d& rgb, double lambda_nm, Extrapolation e) {
  return hatRadiance(lambda_nm, e).dot(samplesOf(rgb, e));
}

double observedRadiance(const Eigen::Vector3d& rgb, double lambda_nm, double ratio,
                        const Options& options) {
  if (!(ratio > 0.0) || !std::isfinite(ratio)) return 0.0;
  const double src = sourceRadiance(rgb, lambda_nm * ratio, options.extrapolation);
  if (src == 0.0) return 0.0;
  const double gain = options.searchlight ? std::pow(ratio, 1.0 + kSearchlightPower) : ratio;
  return src * gain;
}

Eigen::Vector3d integrateXyz(const std::function<double(double)>& spectrum,
                             std::span<const double> breakpoints) {
  const auto xyz = integrateMany<1>(
      [&spectrum](double l) { return Eigen::Matrix<double, 1, 1>(spectrum(l)); }, breakpoints);
  return whiteNormalisation() * xyz.col(0);
}

Eigen::Matrix<double, 3, kBasisCount> shiftedBasisRgb(double ratio, Extrapolation e) {
  ratio = std::clamp(ratio, kMinRatio, kMaxRatio);
  return shiftedHatRgb(ratio, e) * basisTable(e);
}

Eigen::Vector3d shiftRgbLinear(const Eigen::Vector3d& rgb_linear, double ratio,
                               const Options& options) {
  if (!(ratio > 0.0) || !std::isfinite(ratio)) return Eigen::Vector3d::Zero();
  const Eigen::Vector3d rgb(sanitise(rgb_linear.x()), sanitise(rgb_linear.y()),
                            sanitise(rgb_linear.z()));
  ratio = std::clamp(ratio, kMinRatio, kMaxRatio);
  const double gain = options.searchlight ? std::pow(ratio, kSearchlightPower) : 1.0;
  if (!options.colour_shift) return rgb * gain;
  const Extrapolation e = options.extrapolation;
  const Hats samples = samplesOf(rgb, e);
  static const Eigen::Matrix3d kM = xyzToRec709();
  const auto xyz = integrateMany<1>(
      [e, ratio, &samples](double l) {
        return Eigen::Matrix<double, 1, 1>(ratio * hatRadiance(l * ratio, e).dot(samples));
      },
      observedKnots(ratio));
  return (gain * whiteNormalisation()) * (kM * xyz.col(0));
}

Eigen::Vector3d gamutMap(const Eigen::Vector3d& rgb, GamutMap g) {
  Eigen::Vector3d c = rgb;
  for (int i = 0; i < 3; ++i)
    if (std::isnan(c(i))) c(i) = 0.0;
  const double m = c.minCoeff();
  if (m < 0.0) {
    if (g == GamutMap::kDesaturate) {
      const double y = kLumaR * c.x() + kLumaG * c.y() + kLumaB * c.z();
      if (y > 0.0)
        c = (y + ((c.array() - y) * (y / (y - m)))).matrix();
      else
        c.setZero();
    }
    c = c.cwiseMax(0.0);
  }
  return c.cwiseMin(static_cast<double>(FLT_MAX));
}

Eigen::Vector3f shiftRgb(const Eigen::Vector3f& rgb_linear, double ratio, Options options) {
  if (!(ratio > 0.0) || !std::isfinite(ratio)) return Eigen::Vector3f::Zero();
  ratio = std::clamp(ratio, kMinRatio, kMaxRatio);
  // Shift without the searchlight (always finite), map into the gamut (homogeneous of degree 1,
  // so it commutes with the positive searchlight factor), then scale overflow-safely.
  const bool searchlight = options.searchlight;
  options.searchlight = false;
  const Eigen::Vector3d c =
      gamutMap(shiftRgbLinear(rgb_linear.cast<double>(), ratio, options), options.gamut);
  const double ln_gain = searchlight ? kSearchlightPower * std::log(ratio) : 0.0;
  return Eigen::Vector3d(scaled(c.x(), ln_gain), scaled(c.y(), ln_gain), scaled(c.z(), ln_gain))
      .cast<float>();
}

Eigen::Vector2d chromaticity(const Eigen::Vector3d& rgb_linear) {
  static const Eigen::Matrix3d kInv = xyzToRec709().inverse();
  const Eigen::Vector3d xyz = kInv * rgb_linear;
  const double s = xyz.sum();
  if (!(std::abs(s) > 0.0)) return {0.0, 0.0};
  return {xyz.x() / s, xyz.y() / s};
}

}  // namespace relcam::spectral
