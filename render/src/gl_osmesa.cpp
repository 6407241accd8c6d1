// OSMesa context creation. Kept apart from the glad-based code: osmesa.h pulls in GL/gl.h,
// which glad's header must precede everywhere else.
#include <GL/osmesa.h>
#include <fmt/format.h>

#include <cstdlib>
#include <string>
#include <vector>

#include "gl_loader.h"
#include "relcam/render/gl_backend.h"

namespace relcam::render {
namespace {

void* osmesaProc(const char* name) { return reinterpret_cast<void*>(OSMesaGetProcAddress(name)); }
void osmesaRelease() { OSMesaMakeCurrent(nullptr, nullptr, 0, 0, 0); }

class OsMesaContext final : public GlContext {
 public:
  OsMesaContext(OSMesaContext ctx) : ctx_(ctx), buffer_(16 * 16 * 4) {}
  ~OsMesaContext() override { OSMesaDestroyContext(ctx_); }
  OsMesaContext(const OsMesaContext&) = delete;
  OsMesaContext& operator=(const OsMesaContext&) = delete;

  bool bind() {
    detail::enterLibrary(&osmesaProc, &osmesaRelease);
    return OSMesaMakeCurrent(ctx_, buffer_.data(), GL_UNSIGNED_BYTE, 16, 16);
  }
  Expected<void> makeCurrent() override {
    if (!bind()) return fail(ErrorCode::kUnsupported, "OSMesaMakeCurrent failed");
    // Another library's context (EGL) may have been current: its entry points go.
    return detail::useGl(&osmesaProc);
  }
  /// Read once, while this context is current: right whichever context is current later.
  void readStrings() { description_ = detail::glDescribe(); }
  std::string describe() const override { return description_; }

 private:
  OSMesaContext ctx_;
  std::vector<unsigned char> buffer_;
  std::string description_;
};

}  // namespace

Expected<std::unique_ptr<GlContext>> createOsMesaContext(int rasterizer_threads) {
  if (rasterizer_threads > 0) {
    // overwrite = 0: a user's LP_NUM_THREADS wins.
    setenv("LP_NUM_THREADS", std::to_string(rasterizer_threads).c_str(), 0);
  }
  const int attribs[] = {OSMESA_FORMAT,
                         OSMESA_RGBA,
                         OSMESA_DEPTH_BITS,
                         0,
                         OSMESA_STENCIL_BITS,
                         0,
                         OSMESA_PROFILE,
                         OSMESA_CORE_PROFILE,
                         OSMESA_CONTEXT_MAJOR_VERSION,
                         4,
                         OSMESA_CONTEXT_MINOR_VERSION,
                         5,
                         0};
  OSMesaContext ctx = OSMesaCreateContextAttribs(attribs, nullptr);
  if (!ctx) {
    return fail(ErrorCode::kUnsupported,
                "OSMesa could not create an OpenGL 4.5 core context (Mesa >= 20 with llvmpipe "
                "is needed; LIBGL_ALWAYS_SOFTWARE and GALLIUM_DRIVER=llvmpipe may help)");
  }
  auto context = std::make_unique<OsMesaContext>(ctx);
  if (!context->bind()) return fail(ErrorCode::kUnsupported, "OSMesaMakeCurrent failed");
  if (auto ok = detail::loadGl(&osmesaProc); !ok) return std::unexpected(ok.error());
  context->readStrings();
  return std::unique_ptr<GlContext>(std::move(context));
}

}  // namespace relcam::render
