#include "relcam/render/image.h"

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <span>

#include "relcam/common/atomic_file.h"

namespace relcam::render {

float srgbToLinear(float v) {
  return v <= 0.04045f ? v / 12.92f : std::pow((v + 0.055f) / 1.055f, 2.4f);
}

float linearToSrgb(float v) {
  if (!(v > 0.0f)) return 0.0f;
  if (v >= 1.0f) return 1.0f;
  return v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
}

namespace {

/// An image file opened for reading, or an error naming it.
Expected<std::unique_ptr<OIIO::ImageInput>> openImageInput(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return fail(ErrorCode::kIo, fmt::format("{}: no such image file", path.string()));
  }
  auto in = OIIO::ImageInput::open(path.string());
  if (!in) {
    return fail(ErrorCode::kParse,
                fmt::format("{}: cannot read image: {}", path.string(), OIIO::geterror()));
  }
  return in;
}

}  // namespace

Expected<ImageHeader> probeImage(const std::filesystem::path& path) {
  auto in = openImageInput(path);
  if (!in) return std::unexpected(in.error());
  const OIIO::ImageSpec& spec = (*in)->spec();
  return ImageHeader{spec.width, spec.height, spec.nchannels};
}

Expected<Image> loadImage(const std::filesystem::path& path) {
  auto opened = openImageInput(path);
  if (!opened) return std::unexpected(opened.error());
  auto& in = *opened;
  const OIIO::ImageSpec& spec = in->spec();
  if (spec.width <= 0 || spec.height <= 0 || spec.width > kMaxImageSide ||
      spec.height > kMaxImageSide || spec.nchannels <= 0 || spec.depth > 1) {
    return fail(ErrorCode::kParse,
                fmt::format("{}: unsupported image size {}x{}x{} with {} channels (at most {} "
                            "pixels a side, 2D)",
                            path.string(), spec.width, spec.height, spec.depth, spec.nchannels,
                            kMaxImageSide));
  }
  const int nch = std::min(spec.nchannels, 4);
  std::vector<float> raw(std::size_t(spec.width) * spec.height * nch);
  if (!in->read_image(0, 0, 0, nch, OIIO::TypeDesc::FLOAT, raw.data())) {
    return fail(ErrorCode::kParse,
                fmt::format("{}: read failed: {}", path.string(), in->geterror()));
  }
  const std::string cs = spec.get_string_attribute("oiio:ColorSpace", "");
  const bool is_float = spec.format.is_floating_point();
  bool srgb = !is_float;
  if (!cs.empty()) {
    std::string lower = cs;
    std::transform(lower.begin(), lower.end(), lower.begin(),
                   [](unsigned char c) { return char(std::tolower(c)); });
    if (lower.find("linear") != std::string::npos || lower == "scene_linear") srgb = false;
    if (lower.find("srgb") != std::string::npos) srgb = true;
  }
  // Alpha: a 2-channel image is luminance + alpha, 4 channels RGBA; others have none.
  const int alpha_ch = (nch == 2) ? 1 : (nch == 4 ? 3 : -1);
  Image img(spec.width, spec.height);
  const std::size_t n = std::size_t(spec.width) * spec.height;
  for (std::size_t i = 0; i < n; ++i) {
    const float* s = &raw[i * nch];
    float* d = &img.rgba[i * 4];
    const int colour = (nch >= 3) ? 3 : 1;
    for (int c = 0; c < 3; ++c) {
      float v = s[colour == 3 ? c : 0];
      if (!std::isfinite(v)) v = 0.0f;  // a corrupt texel must not poison every filter
      d[c] = srgb ? srgbToLinear(v) : std::max(v, 0.0f);
    }
    d[3] = alpha_ch >= 0 ? std::clamp(s[alpha_ch], 0.0f, 1.0f) : 1.0f;
  }
  return img;
}

namespace {

Expected<void> writeWithOiio(const std::filesystem::path& path, const std::string& format_name,
                             const OIIO::ImageSpec& spec, const void* pixels,
                             OIIO::TypeDesc pixel_type) {
  std::vector<unsigned char> buffer;
  buffer.reserve(std::size_t(spec.image_bytes()) / 2 + 4096);
  OIIO::Filesystem::IOVecOutput proxy(buffer);
  auto out = OIIO::ImageOutput::create(format_name);
  if (!out) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("no OpenImageIO writer for {}: {}", format_name, OIIO::geterror()));
  }
  if (!out->supports("ioproxy") || !out->set_ioproxy(&proxy)) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("the {} writer cannot write to memory", format_name));
  }
  const std::string name = "memory." + format_name;
  if (!out->open(name, spec) || !out->write_image(pixel_type, pixels) || !out->close()) {
    return fail(ErrorCode::kIo,
                fmt::format("{}: encoding failed: {}", path.string(), out->geterror()));
  }
  return writeFileAtomic(path, std::as_bytes(std::span(buffer.data(), buffer.size())));
}

float toneMap(float v, ToneMap op) {
  switch (op) {
    case ToneMap::kClamp: return v;
    case ToneMap::kReinhard: return v / (1.0f + v);
    case ToneMap::kAcesFilmic: {  // Narkowicz's fit of the ACES RRT + ODT
      const float a = 2.51f, b = 0.03f, c = 2.43f, d = 0.59f, e = 0.14f;
      return std::clamp((v * (a * v + b)) / (v * (c * v + d) + e), 0.0f, 1.0f);
    }
  }
  return v;
}

}  // namespace

Expected<ToneMap> parseToneMap(std::string_view name) {
  if (name == "clamp") return ToneMap::kClamp;
  if (name == "reinhard") return ToneMap::kReinhard;
  if (name == "aces") return ToneMap::kAcesFilmic;
  return fail(ErrorCode::kInvalidArgument,
              fmt::format("unknown tone map '{}' (clamp, reinhard, aces)", name));
}

Expected<void> writeExr(const std::filesystem::path& path, const Image& image,
                        const Metadata& metadata, bool half) {
  if (image.empty()) return fail(ErrorCode::kInvalidArgument, "writeExr: empty image");
  OIIO::ImageSpec spec(image.width, image.height, 4,
                       half ? OIIO::TypeDesc::HALF : OIIO::TypeDesc::FLOAT);
  spec.attribute("compression", "zip");
  spec.attribute("oiio:ColorSpace", "Linear");
  for (const auto& [k, v] : metadata) {
    // "DateTime" is the standard attribute (OpenEXR writes the time of writing when it is
    // absent, which makes two renders of one frame differ); everything else is ours.
    spec.attribute(k == "DateTime" ? k : "relcam:" + k, v);
  }
  return writeWithOiio(path, "exr", spec, image.rgba.data(), OIIO::TypeDesc::FLOAT);
}

std::vector<unsigned char> toSrgb8(const Image& image, const PngOptions& options, int channels) {
  const float scale = float(std::exp2(options.exposure_ev));
  // sRGB encoding through a table over [0, 1] in steps of 2^-16 instead of a pow() per
  // channel (the finest code interval, at the dark end, is 3e-4 wide: only values within
  // 1.5e-5 of a threshold can round the other way).
  static const std::vector<unsigned char> codes = [] {
    std::vector<unsigned char> t(65537);
    for (std::size_t k = 0; k < t.size(); ++k) {
      t[k] = static_cast<unsigned char>(std::lround(linearToSrgb(float(k) / 65536.0f) * 255.0f));
    }
    return t;
  }();
  const std::size_t n = std::size_t(image.width) * std::size_t(image.height);
  const auto nch = std::size_t(channels);
  std::vector<unsigned char> bytes(n * nch);
  for (std::size_t p = 0; p < n; ++p) {
    const float* src = &image.rgba[p * 4];
    unsigned char* dst = &bytes[p * nch];
    for (int c = 0; c < 3; ++c) {
      float v = src[c];
      if (!std::isfinite(v)) v = 0.0f;
      v = std::clamp(toneMap(v * scale, options.tone_map), 0.0f, 1.0f);
      dst[c] = codes[std::size_t(v * 65536.0f + 0.5f)];
    }
    if (nch == 4) {
      const float a = std::isfinite(src[3]) ? std::clamp(src[3], 0.0f, 1.0f) : 0.0f;
      dst[3] = static_cast<unsigned char>(std::lround(a * 255.0f));
    }
  }
  return bytes;
}

Expected<void> writePng(const std::filesystem::path& path, const Image& image,
                        const PngOptions& options) {
  if (image.empty()) return fail(ErrorCode::kInvalidArgument, "writePng: empty image");
  // Alpha is written only where some pixel is not fully covered.
  bool opaque = true;
  for (std::size_t i = 3; i < image.rgba.size() && opaque; i += 4) opaque = image.rgba[i] >= 1.0f;
  const int nch = opaque ? 3 : 4;
  const std::vector<unsigned char> bytes = toSrgb8(image, options, nch);
  OIIO::ImageSpec spec(image.width, image.height, nch, OIIO::TypeDesc::UINT8);
  spec.attribute("oiio:ColorSpace", "sRGB");
  // zlib level 1 and the Sub filter only: several times faster than the defaults for 10-20 %
  // more bytes; movie frames are written at video rates.
  spec.attribute("png:compressionLevel", options.compression_level);
  spec.attribute("png:filter", 16);  // PNG_FILTER_SUB
  return writeWithOiio(path, "png", spec, bytes.data(), OIIO::TypeDesc::UINT8);
}

Expected<void> writeImage(const std::filesystem::path& path, const Image& image,
                          const Metadata& metadata, const PngOptions& png) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return char(std::tolower(c)); });
  if (ext == ".exr") return writeExr(path, image, metadata);
  if (ext == ".png") return writePng(path, image, png);
  return fail(ErrorCode::kInvalidArgument,
              fmt::format("{}: output must end in .exr or .png", path.string()));
}

std::size_t countNonFinite(const Image& image) {
  std::size_t bad = 0;
  for (std::size_t i = 0; i < image.rgba.size(); i += 4) {
    bool ok = true;
    for (int c = 0; c < 4; ++c) ok = ok && std::isfinite(image.rgba[i + c]);
    bad += ok ? 0 : 1;
  }
  return bad;
}

Quality compareImages(const Image& test, const Image& reference, double peak,
                      const std::vector<unsigned char>& mask) {
  Quality q;
  if (test.width != reference.width || test.height != reference.height) return q;
  const int w = test.width, h = test.height;
  auto in_mask = [&](int x, int y) { return mask.empty() || mask[std::size_t(y) * w + x] != 0; };
  auto clampv = [&](float v) { return std::clamp(double(v), 0.0, peak); };
  double se = 0.0;
  std::size_t n = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (!in_mask(x, y)) continue;
      for (int c = 0; c < 3; ++c) {
        const double d = clampv(test.px(x, y)[c]) - clampv(reference.px(x, y)[c]);
        se += d * d;
      }
      ++n;
    }
  }
  q.pixels = n;
  if (n == 0) return q;
  const double mse = se / (3.0 * double(n));
  q.rmse = std::sqrt(mse);
  q.psnr_db = mse > 0 ? 10.0 * std::log10(peak * peak / mse) : 200.0;
  // SSIM on luma, 8x8 windows with stride 4 (Wang et al. 2004 constants).
  auto luma = [&](const Image& im, int x, int y) {
    const float* p = im.px(x, y);
    return (0.2126 * clampv(p[0]) + 0.7152 * clampv(p[1]) + 0.0722 * clampv(p[2])) / peak;
  };
  const double c1 = 0.01 * 0.01, c2 = 0.03 * 0.03;
  double sum = 0.0;
  std::size_t windows = 0;
  for (int y0 = 0; y0 + 8 <= h; y0 += 4) {
    for (int x0 = 0; x0 + 8 <= w; x0 += 4) {
      if (!in_mask(x0 + 4, y0 + 4)) continue;
      double ma = 0, mb = 0, va = 0, vb = 0, cov = 0;
      for (int y = y0; y < y0 + 8; ++y) {
        for (int x = x0; x < x0 + 8; ++x) {
          ma += luma(test, x, y);
          mb += luma(reference, x, y);
        }
      }
      ma /= 64.0;
      mb /= 64.0;
      for (int y = y0; y < y0 + 8; ++y) {
        for (int x = x0; x < x0 + 8; ++x) {
          const double a = luma(test, x, y) - ma, b = luma(reference, x, y) - mb;
          va += a * a;
          vb += b * b;
          cov += a * b;
        }
      }
      va /= 63.0;
      vb /= 63.0;
      cov /= 63.0;
      sum += ((2 * ma * mb + c1) * (2 * cov + c2)) / ((ma * ma + mb * mb + c1) * (va + vb + c2));
      ++windows;
    }
  }
  q.ssim = windows ? sum / double(windows) : 1.0;
  return q;
}

}  // namespace relcam::render
