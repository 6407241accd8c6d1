#pragma once
// Float RGBA images and their files: loading any OpenImageIO format (8-bit sRGB decoded to
// linear), writing linear EXR with metadata and tone-mapped sRGB PNG, both atomically.

#include <cstddef>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "relcam/common/error.h"

namespace relcam::render {

/// Linear RGBA, 32-bit float, row-major, row 0 at the top. Alpha is coverage.
struct Image {
  int width = 0, height = 0;
  std::vector<float> rgba;

  Image() = default;
  Image(int w, int h) : width(w), height(h), rgba(std::size_t(w) * std::size_t(h) * 4, 0.0f) {}
  [[nodiscard]] float* px(int x, int y) { return &rgba[(std::size_t(y) * width + x) * 4]; }
  [[nodiscard]] const float* px(int x, int y) const {
    return &rgba[(std::size_t(y) * width + x) * 4];
  }
  [[nodiscard]] bool empty() const { return width <= 0 || height <= 0; }
};

/// Limits for untrusted image files.
inline constexpr int kMaxImageSide = 32768;

/// Loads an image. 8-bit and 16-bit integer files are taken as sRGB unless their metadata says
/// linear; float files as linear Rec.709. Missing alpha becomes 1.
[[nodiscard]] Expected<Image> loadImage(const std::filesystem::path& path);

/// An image file's header: its size and channels, without decoding the pixels.
struct ImageHeader {
  int width = 0, height = 0, channels = 0;
};
[[nodiscard]] Expected<ImageHeader> probeImage(const std::filesystem::path& path);

using Metadata = std::vector<std::pair<std::string, std::string>>;

/// Linear EXR (half or float), metadata as string attributes ("relcam:KEY"; a "DateTime" entry
/// sets the standard attribute, else OpenEXR stamps the time of writing); written atomically.
[[nodiscard]] Expected<void> writeExr(const std::filesystem::path& path, const Image& image,
                                      const Metadata& metadata = {}, bool half = true);

enum class ToneMap { kClamp, kReinhard, kAcesFilmic };
[[nodiscard]] Expected<ToneMap> parseToneMap(std::string_view name);

struct PngOptions {
  double exposure_ev = 0.0;  ///< linear values are scaled by 2^exposure before tone mapping
  ToneMap tone_map = ToneMap::kClamp;
  int compression_level = 1;  ///< zlib level 0..9
};

/// 8-bit sRGB after exposure and tone mapping, `channels` 3 (RGB) or 4 (RGBA), row 0 first.
[[nodiscard]] std::vector<unsigned char> toSrgb8(const Image& image, const PngOptions& options,
                                                 int channels);

/// 8-bit sRGB PNG (RGB, or RGBA where coverage < 1) after exposure and tone mapping; written
/// atomically.
[[nodiscard]] Expected<void> writePng(const std::filesystem::path& path, const Image& image,
                                      const PngOptions& options = {});

/// Writes EXR or PNG by extension (.exr, .png).
[[nodiscard]] Expected<void> writeImage(const std::filesystem::path& path, const Image& image,
                                        const Metadata& metadata, const PngOptions& png);

/// sRGB transfer functions (IEC 61966-2-1).
[[nodiscard]] float srgbToLinear(float v);
[[nodiscard]] float linearToSrgb(float v);

/// Peak signal-to-noise ratio (dB) of the RGB channels after clamping to [0, peak], and the
/// mean structural similarity of their luma (8x8 windows); both over pixels where `mask` (if
/// non-empty) is non-zero.
struct Quality {
  double psnr_db = 0.0, ssim = 0.0, rmse = 0.0;
  std::size_t pixels = 0;
};
[[nodiscard]] Quality compareImages(const Image& test, const Image& reference, double peak = 1.0,
                                    const std::vector<unsigned char>& mask = {});

/// Number of pixels with a NaN or infinite channel.
[[nodiscard]] std::size_t countNonFinite(const Image& image);

}  // namespace relcam::render
