#pragma once
// Spectral colour shift for a relativistic observer (docs/colour.md).
//
// Model. A linear Rec.709 (D65) RGB value is read as a reflectance R(lambda) built from Smits'
// (1999) seven basis spectra, lit by a blackbody white of kWhiteTemperatureK, so the source's
// spectral radiance per unit wavelength is I_src(lambda) = R(lambda) W(lambda). Smits' method is
// homogeneous of degree 1 and piecewise linear in RGB, so HDR values scale exactly and, for one
// frequency ratio D, the shifted colour is a fixed linear combination of 7 shifted basis colours.
//
// Shift. With D = freq_ratio = nu_obs/nu_src (physics.md section 0) and I_nu,obs(nu) =
// D^3 I_nu,src(nu/D), the per-wavelength radiance that is integrated against the CMFs is
// I_lambda,obs(lambda) = D^5 I_lambda,src(D lambda), and its integral over all wavelengths
// scales as D^4. "Searchlight" is that D^4; without it the observed spectrum is
// D I_src(D lambda), which keeps the bolometric radiance of the source.
//
// Colour. XYZ = K int_{360}^{830} I_obs(lambda) {x,y,z}(lambda) dlambda with the Wyman-Sloan-
// Shirley (2013) multi-lobe fit of the CIE 1931 2-degree CMFs (tails continued as the CIE table
// falls), then the XYZ -> Rec.709 matrix derived from the primaries and D65. Smits' published
// basis samples are corrected once per extrapolation mode (by at most 0.36, mostly < 0.07) so
// that the seven unshifted basis colours come back as their ideal RGB exactly; by linearity
// every unshifted colour then round-trips.
//
// Everything here is thread-safe; the corrected bases are computed on first use.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <expected>
#include <functional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "relcam/spectral/shift_glsl.h"

namespace relcam::spectral {

/// Observed wavelength range of the CMF integration, nm.
inline constexpr double kLambdaMinNm = 360.0;
inline constexpr double kLambdaMaxNm = 830.0;
/// Range of Smits' tabulated basis spectra: 10 samples, equally spaced, interpolated linearly.
inline constexpr double kSmitsMinNm = 380.0;
inline constexpr double kSmitsMaxNm = 720.0;
inline constexpr int kSmitsSamples = 10;
/// Temperature of the blackbody white that lights the reflectance (the CCT of D65).
inline constexpr double kWhiteTemperatureK = 6504.0;
/// Second radiation constant h c / k_B in nm K.
inline constexpr double kC2NmK = 1.438776877e7;
/// Power of D applied by the searchlight effect to the whole spectrum (bolometric radiance).
inline constexpr double kSearchlightPower = 4.0;

/// Smits' basis spectra, in the order used by every table and by the shader.
enum class Basis : std::uint8_t {
  kWhite = 0,
  kCyan = 1,
  kMagenta = 2,
  kYellow = 3,
  kRed = 4,
  kGreen = 5,
  kBlue = 6
};
inline constexpr int kBasisCount = 7;

/// What the source spectrum is outside Smits' range [380, 720] nm. It decides the colour of
/// strongly shifted light: the observed 360-830 nm window sees source wavelengths D times longer.
enum class Extrapolation : std::uint8_t {
  kZero = 0,             ///< no light outside [380, 720] nm: strong shifts fade to black
  kFlatReflectance = 1,  ///< R held at its edge value, times the blackbody white (default): a
                         ///< grey shifted by D is a blackbody at D * kWhiteTemperatureK
  kFlatRadiance = 2,     ///< I_src held at its edge value (an unbounded, flat continuum)
};

/// How an out-of-gamut result (a negative channel) is brought back into Rec.709.
enum class GamutMap : std::uint8_t {
  kDesaturate = 0,  ///< move toward the grey of equal luminance until the lowest channel is 0
  kClamp = 1,       ///< clamp negative channels to 0
};

[[nodiscard]] std::string_view extrapolationName(Extrapolation e);
[[nodiscard]] std::string_view basisName(Basis b);

struct Options {
  bool searchlight = true;  ///< multiply by D^4 (bolometric radiance scaling)
  bool colour_shift =
      true;  ///< shift the spectrum; off: the RGB is kept (times D^4 if searchlight)
  Extrapolation extrapolation = Extrapolation::kFlatReflectance;
  GamutMap gamut = GamutMap::kDesaturate;
};

// ---- Building blocks (exposed for tests, the figure and the documentation) -------------------

/// CIE 1931 2-degree colour-matching functions (x-bar, y-bar, z-bar) at `lambda_nm`, from the
/// Wyman-Sloan-Shirley multi-lobe piecewise-Gaussian fit, with the tails replaced where the
/// Gaussians go wrong: exponential at the CIE table's 0.068 /nm beyond 665 nm (x-bar) and 680 nm
/// (y-bar); x-bar and y-bar proportional to z-bar below 420 nm. Continuous for every lambda.
[[nodiscard]] Eigen::Vector3d cie1931Cmf(double lambda_nm);

/// XYZ -> linear Rec.709 RGB, derived from the Rec.709 primaries and the D65 white (x, y).
[[nodiscard]] Eigen::Matrix3d xyzToRec709();
/// Rec.709 luminance weights (the Y row of the inverse matrix), as baked into kShiftGlsl.
inline constexpr float kLumaR = 0.21263901f, kLumaG = 0.71516868f, kLumaB = 0.07219232f;

/// Smits' coefficients of the seven basis spectra for a non-negative RGB (negative and NaN
/// channels count as 0). At most three are non-zero: white, one secondary, one primary.
[[nodiscard]] std::array<double, kBasisCount> smitsCoefficients(const Eigen::Vector3d& rgb);

/// Smits' published samples of basis `b` (10 values over [380, 720] nm).
[[nodiscard]] std::array<double, kSmitsSamples> publishedBasisSamples(Basis b);
/// The samples actually used for extrapolation `e`: the published ones corrected at init so that
/// every unshifted basis colour round-trips exactly (docs/colour.md, "Calibration").
[[nodiscard]] std::array<double, kSmitsSamples> basisSamples(Basis b, Extrapolation e);

/// The (corrected) basis reflectance `b` at `lambda_nm`, extended outside [380, 720] nm by `e`
/// (kFlatRadiance extends like kFlatReflectance here; it differs in sourceRadiance).
[[nodiscard]] double basisReflectance(Basis b, double lambda_nm, Extrapolation e);

/// The blackbody white W(lambda), normalised to 1 at 560 nm.
[[nodiscard]] double whiteIlluminant(double lambda_nm);
/// Blackbody spectral radiance shape at temperature T, normalised to 1 at 560 nm.
[[nodiscard]] double planckNormalised(double lambda_nm, double temperature_k);

/// The source's relative spectral radiance per unit wavelength for `rgb` at `lambda_nm`.
[[nodiscard]] double sourceRadiance(const Eigen::Vector3d& rgb, double lambda_nm, Extrapolation e);
/// The observed spectral radiance per unit wavelength: D^5 I_src(D lambda) with the
/// searchlight, D I_src(D lambda) without it (colour_shift is ignored here).
[[nodiscard]] double observedRadiance(const Eigen::Vector3d& rgb, double lambda_nm, double ratio,
                                      const Options& options);

/// XYZ of a spectrum over [kLambdaMinNm, kLambdaMaxNm], by composite 5-point Gauss-Legendre on
/// panels of at most 4 nm, split at the CMF lobe centres and at `breakpoints` (kinks of the
/// spectrum). Scaled by K = 1 / int W(lambda) y-bar(lambda) dlambda (the white has Y near 1).
[[nodiscard]] Eigen::Vector3d integrateXyz(const std::function<double(double)>& spectrum,
                                           std::span<const double> breakpoints = {});

/// The seven basis colours shifted by `ratio` without searchlight, before gamut mapping: column i
/// is basis i in linear Rec.709.
[[nodiscard]] Eigen::Matrix<double, 3, kBasisCount> shiftedBasisRgb(double ratio, Extrapolation e);

/// The shifted colour in double precision, before gamut mapping (may have negative channels).
[[nodiscard]] Eigen::Vector3d shiftRgbLinear(const Eigen::Vector3d& rgb_linear, double ratio,
                                             const Options& options = {});

/// Brings a colour into the gamut: non-negative, finite (clamped to FLT_MAX).
[[nodiscard]] Eigen::Vector3d gamutMap(const Eigen::Vector3d& rgb, GamutMap g);

/// The exact (integrated) shift of a linear Rec.709 colour by freq_ratio `ratio`: finite and
/// non-negative for every input; non-positive or non-finite ratios give black; ratios are
/// clamped to [1e-12, 1e12]. About 20 us a call (use ShiftTable for images).
[[nodiscard]] Eigen::Vector3f shiftRgb(const Eigen::Vector3f& rgb_linear, double ratio,
                                       Options options = {});

/// CIE (x, y) chromaticity of a linear Rec.709 colour (through the inverse of xyzToRec709()).
[[nodiscard]] Eigen::Vector2d chromaticity(const Eigen::Vector3d& rgb_linear);

// ---- The shift table (GPU path) ------------------------------------------------------------

struct TableOptions {
  double ratio_min = 1.0 / 50.0;
  double ratio_max = 50.0;
  /// Samples in ln D (docs/colour.md: 6145 keeps the default table within kTableErrorBudget).
  /// Odd sizes with ratio_min = 1/ratio_max put D = 1 on a node.
  int size = 6145;
  Extrapolation extrapolation = Extrapolation::kFlatReflectance;
};

/// ln of the scale stored for a ratio whose seven basis colours are all exactly 0.
inline constexpr float kLnScaleFloor = -200.0f;

/// What ShiftTable::maxError measured.
struct TableError {
  double max_error = 0.0;  ///< max |table - exact|_inf / max(|exact|_inf, floor)
  double at_ratio = 0.0;   ///< where it occurred
  int at_colour = -1;      ///< index into the colours passed
  long probes = 0;
};

/// For `size` ratios D_j = exp(ln_min + j (ln_max - ln_min)/(size - 1)) the seven shifted basis
/// colours rgb_ij (colour shift only, no searchlight), as an RGBA32F 2D texture of width `size`
/// and height 7: texel (x = j, y = i) = (rgb_ij / s_ij, ln s_ij), basis i in Basis order, with
/// s_ij = max(|r|, |g|, |b|) of rgb_ij. Where rgb_ij is exactly 0 the texel's rgb is 0 and ln s
/// is that of the nearest non-zero node of the row (kLnScaleFloor if there is none). texels()
/// holds the rows one after another (row i starts at float index 4 * size * i), as
/// glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA32F, size, 7, 0, GL_RGBA, GL_FLOAT, texels().data())
/// expects. evaluate() is the CPU twin of kShiftGlsl's relcamShiftRgb, operation by operation:
/// both interpolate rgb / s and ln s linearly in ln D.
class ShiftTable {
 public:
  static std::expected<ShiftTable, std::string> build(const TableOptions& options = {});

  [[nodiscard]] const TableOptions& options() const { return options_; }
  [[nodiscard]] int size() const { return options_.size; }
  [[nodiscard]] float lnRatioMin() const { return ln_min_; }
  [[nodiscard]] float lnRatioMax() const { return ln_max_; }
  [[nodiscard]] double ratioAt(int j) const;
  [[nodiscard]] std::span<const float> texels() const { return texels_; }
  /// The de-normalised basis colour rgb_ij (no searchlight).
  [[nodiscard]] Eigen::Vector3f basisRgb(Basis basis, int j) const;

  /// Interpolates linearly in ln D (clamped to the table's range; the searchlight factor uses
  /// the true D), in float, exactly as relcamShiftRgb does. options.extrapolation is ignored
  /// (the table's own applies). rgb must be finite (NaN and negative channels count as 0).
  [[nodiscard]] Eigen::Vector3f evaluate(const Eigen::Vector3f& rgb_linear, double ratio,
                                         const Options& options = {}) const;

  /// Largest error of evaluate() against shiftRgb() (same options, extrapolation taken from the
  /// table) for `colours`, probed at `probes_per_interval` points inside every interval and at
  /// every node. The error is relative to the exact value, with a floor of `floor` times the
  /// colour's largest channel times the searchlight factor (darker results count absolutely).
  [[nodiscard]] TableError maxError(std::span<const Eigen::Vector3f> colours,
                                    int probes_per_interval = 1, Options options = {},
                                    double floor = 1e-5) const;

 private:
  ShiftTable() = default;
  TableOptions options_;
  float ln_min_ = 0.0f, ln_max_ = 0.0f;
  std::vector<float> texels_;
};

/// The error budget of the default table against shiftRgb, with floor 1e-5 (ShiftTable::maxError;
/// measured 4e-4 for flat reflectance and flat radiance, docs/colour.md).
inline constexpr double kTableErrorBudget = 1e-3;

}  // namespace relcam::spectral
