// relcam_spectral_figure: the colour-shift figure of docs/colour.md and the measured figures.
//
//   relcam_spectral_figure [--out DIR] [--width W] [--report]
//
// Writes DIR/colour_shift.ppm (the strip), DIR/colour_shift.csv (chromaticity and luminance
// against D) and DIR/colour_shift.png (the strip with axes, through gnuplot). --report prints the
// round-trip errors, the CMF checks, the table errors and the timings quoted in docs/colour.md.

#include <Eigen/LU>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "relcam/common/plot.h"
#include "relcam/spectral/spectral.h"

namespace {

namespace sp = relcam::spectral;

struct Swatch {
  const char* name;
  Eigen::Vector3f rgb;  // linear Rec.709
};

// Linear Rec.709 swatches (sRGB-encoded values in the comments).
const Swatch kSwatches[] = {
    {"grey 0.18", {0.18f, 0.18f, 0.18f}},    // 118 118 118
    {"sky blue", {0.242f, 0.617f, 0.831f}},  // 135 206 235
    {"foliage", {0.09f, 0.15f, 0.03f}},      //  84 108  48
    {"skin", {0.62f, 0.40f, 0.29f}},         // 206 170 146
    {"white", {1.0f, 1.0f, 1.0f}},
};

double srgbEncode(double v) {
  v = std::clamp(v, 0.0, 1.0);
  return v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1.0 / 2.4) - 0.055;
}

unsigned char toByte(double v) {
  return static_cast<unsigned char>(std::lround(255.0 * srgbEncode(v)));
}

double luminance(const Eigen::Vector3f& c) {
  return sp::kLumaR * c.x() + sp::kLumaG * c.y() + sp::kLumaB * c.z();
}

int writeFigure(const std::filesystem::path& dir, int width) {
  std::filesystem::create_directories(dir);
  constexpr int kBand = 36, kGap = 18;
  constexpr int kPanels = 3;
  const int n = static_cast<int>(std::size(kSwatches));
  const int panel_h = n * kBand;
  const int height = kPanels * panel_h + (kPanels - 1) * kGap;
  std::vector<unsigned char> img(static_cast<std::size_t>(3) * width * height, 235);
  std::ofstream csv(dir / "colour_shift.csv");
  csv << "# relcam_spectral_figure: colours shifted by D (default options, flat-reflectance)\n"
         "# colour,D,r,g,b (no searchlight),x,y,Y_rel (Y / Y at D=1)\n";
  for (int col = 0; col < width; ++col) {
    const double u = (col + 0.5) / width;
    const double d = std::pow(4.0, 2.0 * u - 1.0);  // 1/4 .. 4
    for (int s = 0; s < n; ++s) {
      sp::Options colour_only;
      colour_only.searchlight = false;
      const Eigen::Vector3f c = sp::shiftRgb(kSwatches[s].rgb, d, colour_only);
      const Eigen::Vector3f full = sp::shiftRgb(kSwatches[s].rgb, d, sp::Options{});
      // Panel 0: colour shift only, fixed exposure (the unshifted swatch as it is).
      // Panel 1: with the searchlight D^4, luminance tone-mapped Y/(1+Y) after exposure 2.
      // Panel 2: hue only, each pixel scaled so that its largest channel is 1.
      Eigen::Vector3f out[kPanels];
      out[0] = c;
      const double y = 2.0 * luminance(full);
      out[1] = y > 0.0 ? Eigen::Vector3f(full * static_cast<float>(2.0 / (1.0 + y))) : full;
      const float m = c.maxCoeff();
      out[2] = m > 0.0f ? Eigen::Vector3f(c / m) : c;
      for (int p = 0; p < kPanels; ++p) {
        for (int r = 0; r < kBand - 2; ++r) {
          const int row = p * (panel_h + kGap) + s * kBand + r;
          unsigned char* px = &img[3 * (static_cast<std::size_t>(row) * width + col)];
          for (int k = 0; k < 3; ++k) px[k] = toByte(out[p](k));
        }
      }
      if (col % 4 == 0) {
        const Eigen::Vector2d xy = sp::chromaticity(c.cast<double>());
        const double y1 = luminance(kSwatches[s].rgb);
        csv << '"' << kSwatches[s].name << "\"," << d << ',' << c.x() << ',' << c.y() << ','
            << c.z() << ',' << xy.x() << ',' << xy.y() << ',' << luminance(c) / y1 << '\n';
      }
    }
  }
  {
    std::ofstream ppm(dir / "colour_shift.ppm", std::ios::binary);
    ppm << "P6\n" << width << ' ' << height << "\n255\n";
    ppm.write(reinterpret_cast<const char*>(img.data()), static_cast<std::streamsize>(img.size()));
    std::ofstream raw(dir / "colour_shift.rgb", std::ios::binary);
    raw.write(reinterpret_cast<const char*>(img.data()), static_cast<std::streamsize>(img.size()));
  }
  // The PNG: the strip as an rgbimage over x = log2 D, with the bands labelled.
  std::string ytics;
  for (int p = 0; p < kPanels; ++p) {
    for (int s = 0; s < n; ++s) {
      const double yc = height - (p * (panel_h + kGap) + s * kBand + kBand / 2.0);
      ytics += (ytics.empty() ? "" : ", ") + relcam::gnuplotQuote(kSwatches[s].name) + " " +
               std::to_string(yc);
    }
  }
  const char* titles[kPanels] = {"colour shift only (bolometric radiance kept)",
                                 "with searchlight D^{4} (tone-mapped)",
                                 "hue (largest channel = 1)"};
  std::string labels;
  for (int p = 0; p < kPanels; ++p) {
    const double yt = height - p * (panel_h + kGap) + 8;
    labels += "set label " + std::to_string(p + 1) + " " + relcam::gnuplotQuote(titles[p]) +
              " at graph 0.01, first " + std::to_string(yt - 0.0) + " front font 'Sans,9'\n";
  }
  const std::string raw = (dir / "colour_shift.rgb").string();
  const std::string script =
      "set title 'relcam: colours shifted by D = {/Symbol n}_{obs}/{/Symbol n}_{src} (Smits + 6504 "
      "K white, CIE 1931)'\n"
      "set xlabel 'D'\nset xrange [-2:2]\nset yrange [0:" +
      std::to_string(height + 14) +
      "]\n"
      "set xtics ('1/4' -2, '1/2' -1, '1' 0, '2' 1, '4' 2)\n"
      "set ytics (" +
      ytics + ") font 'Sans,8'\nunset key\n" + labels + "plot " + relcam::gnuplotQuote(raw) +
      " binary array=(" + std::to_string(width) + "," + std::to_string(height) +
      ") flipy format='%uchar%uchar%uchar' origin=(-2,0) dx=" + std::to_string(4.0 / width) +
      " dy=1 with rgbimage\n";
  auto r = relcam::plotPng(dir / "colour_shift.png", script, width + 180, height + 110);
  std::filesystem::remove(dir / "colour_shift.rgb");
  if (!r) {
    std::fprintf(stderr, "plot: %s\n", r.error().describe().c_str());
    return 1;
  }
  std::printf("wrote %s/colour_shift.{ppm,csv,png}\n", dir.string().c_str());
  return 0;
}

std::vector<Eigen::Vector3f> reportColours() {
  std::vector<Eigen::Vector3f> c = {{1, 1, 1},
                                    {0.18f, 0.18f, 0.18f},
                                    {0.01f, 0.01f, 0.01f},
                                    {1, 0, 0},
                                    {0, 1, 0},
                                    {0, 0, 1},
                                    {0, 1, 1},
                                    {1, 0, 1},
                                    {1, 1, 0},
                                    {0.9f, 0.1f, 0.5f}};
  for (const Swatch& s : kSwatches) c.push_back(s.rgb);
  return c;
}

int report() {
  const auto colours = reportColours();
  // Round trip at D = 1.
  double rt = 0.0;
  for (const auto& c : colours) {
    const Eigen::Vector3f r = sp::shiftRgb(c, 1.0, {.searchlight = false});
    rt = std::max(rt, static_cast<double>((r - c).cwiseAbs().maxCoeff() / c.maxCoeff()));
  }
  std::printf("round trip at D = 1: max |out - in|_inf / |in|_inf = %.3g over %zu colours\n", rt,
              colours.size());
  // Published basis without correction: the raw round trip and the size of the correction.
  double corr = 0.0;
  for (int b = 0; b < sp::kBasisCount; ++b) {
    const auto p = sp::publishedBasisSamples(static_cast<sp::Basis>(b));
    const auto q = sp::basisSamples(static_cast<sp::Basis>(b), sp::Extrapolation::kFlatReflectance);
    for (int k = 0; k < sp::kSmitsSamples; ++k) corr = std::max(corr, std::abs(q[k] - p[k]));
  }
  std::printf("basis correction (flat-reflectance): max |sample change| = %.4f\n", corr);
  // CMFs.
  const Eigen::Vector3d e = sp::integrateXyz([](double) { return 1.0; }) /
                            sp::integrateXyz([](double) { return 1.0; })(1);
  Eigen::Vector3d raw = Eigen::Vector3d::Zero();
  for (double l = 360.0; l <= 830.0; l += 1.0) raw += sp::cie1931Cmf(l);
  std::printf(
      "CMF fit, 1 nm sums 360-830: x %.4f y %.4f z %.4f (CIE table: 106.866 106.857 "
      "106.892); E white XYZ/Y = %.5f 1 %.5f\n",
      raw.x(), raw.y(), raw.z(), e.x(), e.z());
  // Tables.
  for (int m = 0; m < 3; ++m) {
    const auto ex = static_cast<sp::Extrapolation>(m);
    const auto t0 = std::chrono::steady_clock::now();
    auto table = sp::ShiftTable::build({.extrapolation = ex});
    const double build_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!table) return 1;
    for (double floor : {1e-5, 1e-6}) {
      const sp::TableError err = table->maxError(colours, 1, {}, floor);
      std::printf(
          "table %-16s N=%d (build %.2f s): max error %.3g (floor %.0e) at D = %.4g, "
          "colour %d, %ld probes\n",
          std::string(sp::extrapolationName(ex)).c_str(), table->size(), build_s, err.max_error,
          floor, err.at_ratio, err.at_colour, err.probes);
    }
  }
  // Timings.
  auto table = sp::ShiftTable::build().value();
  constexpr int kCalls = 20000;
  float sink = 0.0f;
  auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < kCalls; ++i)
    sink += sp::shiftRgb(colours[i % colours.size()], std::exp(-3.9 + 7.8 * i / kCalls)).x();
  const double exact_us =
      std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count() /
      kCalls;
  constexpr int kTableCalls = 2000000;
  t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < kTableCalls; ++i)
    sink += table.evaluate(colours[i % colours.size()], std::exp(-3.9 + 7.8 * i / kTableCalls)).x();
  const double table_ns =
      std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count() /
      kTableCalls;
  std::printf("timing: shiftRgb %.1f us/call, ShiftTable::evaluate %.1f ns/call (sink %g)\n",
              exact_us, table_ns, static_cast<double>(sink));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::filesystem::path out = "spectral-figure";
  int width = 512;
  bool do_report = false;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--out") && i + 1 < argc) {
      out = argv[++i];
    } else if (!std::strcmp(argv[i], "--width") && i + 1 < argc) {
      width = std::clamp(std::atoi(argv[++i]), 16, 8192);
    } else if (!std::strcmp(argv[i], "--report")) {
      do_report = true;
    } else {
      std::fprintf(stderr, "usage: %s [--out DIR] [--width W] [--report]\n", argv[0]);
      return 2;
    }
  }
  if (do_report) return report();
  return writeFigure(out, width);
}
