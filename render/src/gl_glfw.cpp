// The GLFW window backend of the preview (same shaders as OSMesa).
#include <glad/gl.h>
//
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "gl_loader.h"
#include "relcam/render/gl_backend.h"
#include "relcam/render/preview.h"

namespace relcam::render {
namespace {

void* glfwProc(const char* name) { return reinterpret_cast<void*>(glfwGetProcAddress(name)); }

struct Input {
  bool dragging = false;
  double last_x = 0, last_y = 0, d_yaw = 0, d_pitch = 0;
  int speed_steps = 0, radius_steps = 0, filter_steps = 0;
  bool toggle_doppler = false, toggle_overlay = false, screenshot = false, quit = false;
};

Input* input(GLFWwindow* w) { return static_cast<Input*>(glfwGetWindowUserPointer(w)); }

void onKey(GLFWwindow* w, int key, int, int action, int) {
  if (action != GLFW_PRESS && action != GLFW_REPEAT) return;
  Input* in = input(w);
  switch (key) {
    case GLFW_KEY_UP: ++in->speed_steps; break;
    case GLFW_KEY_DOWN: --in->speed_steps; break;
    case GLFW_KEY_RIGHT: ++in->radius_steps; break;
    case GLFW_KEY_LEFT: --in->radius_steps; break;
    case GLFW_KEY_F: ++in->filter_steps; break;
    case GLFW_KEY_D: in->toggle_doppler = true; break;
    case GLFW_KEY_S: in->screenshot = true; break;
    case GLFW_KEY_O: in->toggle_overlay = true; break;
    case GLFW_KEY_ESCAPE:
    case GLFW_KEY_Q: in->quit = true; break;
    default: break;
  }
}

void onButton(GLFWwindow* w, int button, int action, int) {
  if (button != GLFW_MOUSE_BUTTON_LEFT) return;
  Input* in = input(w);
  in->dragging = action == GLFW_PRESS;
  glfwGetCursorPos(w, &in->last_x, &in->last_y);
}

void onMove(GLFWwindow* w, double x, double y) {
  Input* in = input(w);
  if (!in->dragging) return;
  in->d_yaw += x - in->last_x;
  in->d_pitch += y - in->last_y;
  in->last_x = x;
  in->last_y = y;
}

/// The band, rows top first (RGBA8).
cv::Mat overlayBand(const std::vector<std::string>& lines, int width) {
  const int h = kPreviewOverlayLinePx * int(lines.size()) + 6;
  cv::Mat band(h, std::max(width, 1), CV_8UC4, cv::Scalar(0, 0, 0, 255));
  for (std::size_t i = 0; i < lines.size(); ++i) {
    cv::putText(band, lines[i], cv::Point(4, kPreviewOverlayLinePx * int(i + 1)),
                cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(255, 255, 255, 255), 1, cv::LINE_AA);
  }
  return band;
}

/// The on-screen overlay: a dark band across the top of the window with white text (the
/// calibration live view's style), drawn by OpenCV into a texture and blitted over the frame
/// from a framebuffer of that texture (no shader, no blending).
class Overlay {
 public:
  Overlay() = default;
  Overlay(const Overlay&) = delete;
  Overlay& operator=(const Overlay&) = delete;
  ~Overlay() {
    if (fbo_) glDeleteFramebuffers(1, &fbo_);
    if (tex_) glDeleteTextures(1, &tex_);
  }

  /// Draws `lines` into the band, `width` pixels wide.
  void set(const std::vector<std::string>& lines, int width) {
    if (width <= 0 || lines.empty()) return;  // a minimised window: keep the last band
    cv::Mat band = overlayBand(lines, width);
    const int h = band.rows;
    cv::flip(band, band, 0);  // GL's rows go bottom first
    if (!tex_) {
      glGenTextures(1, &tex_);
      glGenFramebuffers(1, &fbo_);
    }
    glBindTexture(GL_TEXTURE_2D, tex_);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA8, width, h, 0, GL_RGBA, GL_UNSIGNED_BYTE, band.data);
    glBindTexture(GL_TEXTURE_2D, 0);
    w_ = width;
    h_ = h;
  }

  /// Over the back buffer's top rows (`fb_w` x `fb_h`). False where GL could not blit it (an
  /// incomplete framebuffer or a GL error), which the preview reports once and goes on without.
  [[nodiscard]] bool draw(int fb_w, int fb_h) const {
    if (!tex_ || fb_w <= 0 || fb_h <= 0) return true;
    while (glGetError() != GL_NO_ERROR) {
    }
    glBindFramebuffer(GL_READ_FRAMEBUFFER, fbo_);
    glFramebufferTexture2D(GL_READ_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, tex_, 0);
    const bool complete = glCheckFramebufferStatus(GL_READ_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE;
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, 0);
    if (complete) {
      const int w = std::min(w_, fb_w), h = std::min(h_, fb_h);
      glBlitFramebuffer(0, h_ - h, w, h_, 0, fb_h - h, w, fb_h, GL_COLOR_BUFFER_BIT, GL_NEAREST);
    }
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    return complete && glGetError() == GL_NO_ERROR;
  }

 private:
  GLuint tex_ = 0, fbo_ = 0;
  int w_ = 0, h_ = 0;
};

Expected<void> screenshot(const std::filesystem::path& path, int w, int h) {
  Image img(w, h);
  std::vector<float> rows(std::size_t(w) * h * 4);
  glReadBuffer(GL_BACK);
  glPixelStorei(GL_PACK_ALIGNMENT, 4);
  glReadPixels(0, 0, w, h, GL_RGBA, GL_FLOAT, rows.data());
  for (int y = 0; y < h; ++y) {
    std::copy_n(&rows[std::size_t(h - 1 - y) * w * 4], std::size_t(w) * 4, img.px(0, y));
  }
  return writeImage(path, img, {}, {});
}

}  // namespace

std::string previewOverlayView(const physics::MetricParams& metric, const FrameSettings& settings) {
  return fmt::format("{} | {}{}", metric.describe(), filterName(settings.filter),
                     settings.doppler ? " | colour shift" : "");
}

Image previewOverlayBand(const std::vector<std::string>& lines, int width) {
  const cv::Mat band = overlayBand(lines, width);
  Image img(band.cols, band.rows);
  for (int y = 0; y < band.rows; ++y) {
    for (int x = 0; x < band.cols; ++x) {
      const cv::Vec4b& p = band.at<cv::Vec4b>(y, x);
      for (int c = 0; c < 4; ++c) img.px(x, y)[c] = float(p[c]) / 255.0f;
    }
  }
  return img;
}

Expected<void> runPreview(const PanoramaSource& panorama, FrameRenderer::Frame frame,
                          const PreviewOptions& options) {
  if (!glfwInit()) {
    return fail(ErrorCode::kUnsupported,
                "GLFW could not start (no display? run under xvfb-run, or use relcam render)");
  }
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 4);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 5);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_RESIZABLE, GLFW_FALSE);
  OutputCamera& cam = frame.settings.camera;
  GLFWwindow* win = glfwCreateWindow(cam.width, cam.height, "relcam preview", nullptr, nullptr);
  if (!win) {
    glfwTerminate();
    return fail(ErrorCode::kUnsupported, "GLFW could not open an OpenGL 4.5 core window");
  }
  glfwMakeContextCurrent(win);
  glfwSwapInterval(0);
  Expected<void> result;
  {
    if (auto ok = detail::loadGl(&glfwProc); !ok) {
      glfwDestroyWindow(win);
      glfwTerminate();
      return ok;
    }
    auto gl = GlRenderer::create();
    if (!gl) {
      glfwDestroyWindow(win);
      glfwTerminate();
      return std::unexpected(gl.error());
    }
    if (auto ok = (*gl)->setPanorama(panorama.cube(panorama.faceSize()), panorama.exact); !ok) {
      result = ok;
    }
    Input in;
    glfwSetWindowUserPointer(win, &in);
    glfwSetKeyCallback(win, onKey);
    glfwSetMouseButtonCallback(win, onButton);
    glfwSetCursorPosCallback(win, onMove);
    std::string table_key;
    GpuTable table;
    using Clock = std::chrono::steady_clock;
    auto last_print = Clock::now();
    double ms_avg = 0;
    const Filter filters[] = {Filter::kBilinear, Filter::kTrilinear, Filter::kFootprint,
                              Filter::kSupersample, Filter::kNearest};
    int filter_index = 0;
    Overlay overlay;
    bool show_overlay = options.overlay;
    auto last_overlay = Clock::now() - std::chrono::seconds(1);
    std::string overlay_view;  // what the band shows, but for the frame time
    for (int n = 0; result && !glfwWindowShouldClose(win) && !in.quit; ++n) {
      glfwPollEvents();
      // Apply the input.
      const double deg_per_px = cam.fov_deg / cam.width;
      cam.yaw -= degToRad(in.d_yaw * deg_per_px);
      cam.pitch = std::clamp(cam.pitch + degToRad(in.d_pitch * deg_per_px), -1.55, 1.55);
      in.d_yaw = in.d_pitch = 0;
      auto& m = frame.view.metric;
      if (in.speed_steps != 0) {
        if (m.kind == physics::MetricKind::kAlcubierre) {
          m.v = std::max(0.0, m.v + 0.1 * in.speed_steps);
        } else if (m.kind == physics::MetricKind::kMinkowski) {
          m.beta = std::clamp(m.beta + 0.02 * in.speed_steps, -0.999, 0.999);
        }
        in.speed_steps = 0;
      }
      if (in.radius_steps != 0) {
        if (m.kind == physics::MetricKind::kSchwarzschild || m.kind == physics::MetricKind::kKerr) {
          m.r_obs = std::max(m.r_obs * std::pow(1.05, in.radius_steps), 2.0005);
        }
        in.radius_steps = 0;
      }
      if (in.filter_steps != 0) {
        filter_index = (filter_index + in.filter_steps) % 5;
        frame.settings.filter.filter = filters[filter_index];
        in.filter_steps = 0;
      }
      if (in.toggle_doppler) {
        frame.settings.doppler = !frame.settings.doppler;
        in.toggle_doppler = false;
      }
      if (in.toggle_overlay) {
        show_overlay = !show_overlay;
        in.toggle_overlay = false;
      }
      if (auto ok = m.validate(); !ok) {
        result = ok;
        break;
      }
      const auto t0 = Clock::now();
      const double budget = cameraBudgetRad(cam, frame.budget_px);
      const std::string key = fmt::format("{}|{}", m.describe(), budget);
      if (key != table_key) {
        auto t = makeGpuTable(m, frame.method, budget);
        if (!t) {
          result = std::unexpected(t.error());
          break;
        }
        table = std::move(*t);
        table_key = key;
      }
      if (auto ok = (*gl)->setView(table, frame.view); !ok) {
        result = ok;
        break;
      }
      int fw = 0, fh = 0;
      glfwGetFramebufferSize(win, &fw, &fh);
      if (auto ok = (*gl)->draw(frame.settings, fw, fh); !ok) {
        result = ok;
        break;
      }
      glFinish();
      const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      ms_avg = n == 0 ? ms : 0.9 * ms_avg + 0.1 * ms;
      if (show_overlay) {
        // The frame time four times a second (readable), the view at once when it changes.
        const std::string view = previewOverlayView(m, frame.settings);
        if (view != overlay_view || Clock::now() - last_overlay > std::chrono::milliseconds(250)) {
          overlay.set({view, fmt::format("{:.1f} ms a frame ({:.0f} fps)  drag: look, Up/Down: "
                                         "speed, Left/Right: radius, F D O S Esc",
                                         ms_avg, 1000.0 / std::max(ms_avg, 1e-3))},
                      fw);
          overlay_view = view;
          last_overlay = Clock::now();
        }
        if (!overlay.draw(fw, fh)) {
          std::fprintf(stderr,
                       "relcam preview: the overlay could not be drawn on this GL; going on "
                       "without it\n");
          show_overlay = false;
        }
      }
      const bool last = options.max_frames > 0 && n + 1 >= options.max_frames;
      if ((in.screenshot || last) && !options.screenshot.empty()) {
        if (auto ok = screenshot(options.screenshot, fw, fh); !ok) result = ok;
        in.screenshot = false;
      }
      glfwSwapBuffers(win);
      glfwSetWindowTitle(win, fmt::format("relcam preview: {} | {} | {:.1f} ms", m.describe(),
                                          filterName(frame.settings.filter), ms_avg)
                                  .c_str());
      if (options.print_timing && Clock::now() - last_print > std::chrono::seconds(1)) {
        std::fprintf(stderr, "relcam preview: %s, %s, %.1f ms per frame\n", m.describe().c_str(),
                     filterName(frame.settings.filter).c_str(), ms_avg);
        last_print = Clock::now();
      }
      if (last) break;
    }
  }  // the renderer's GL objects go before the context
  glfwDestroyWindow(win);
  glfwTerminate();
  return result;
}

}  // namespace relcam::render
