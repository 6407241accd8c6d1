#include "relcam/calib/live_view.h"

#include <GL/gl.h>
#include <GLFW/glfw3.h>
#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "median.h"
#include "relcam/common/atomic_file.h"

namespace relcam::calib {

namespace {

using detail::median;

/// The rotation r minimising sum w_i |r a_i - b_i|^2 (Kabsch).
Eigen::Matrix3d kabsch(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b,
                       const std::vector<bool>& use) {
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (use[i]) h += b[i] * a[i].transpose();
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  return svd.matrixU() * d * svd.matrixV().transpose();
}

}  // namespace

struct LiveTracker::Impl {
  lens::Lens lens;
  double focal_px = 1;
  cv::Mat prev_gray, ref_gray;
  std::vector<cv::Point2f> ref, cur;  ///< reference and current pixel (OpenCV's convention)
  std::vector<std::vector<cv::Point2f>> trails;
  bool need_reset = true;
};

LiveTracker::LiveTracker(lens::Lens lens) : impl_(std::make_unique<Impl>()) {
  impl_->lens = lens;
  impl_->focal_px = lensToArray(lens)[0];
}
LiveTracker::~LiveTracker() = default;
void LiveTracker::reset() { impl_->need_reset = true; }

LiveStats LiveTracker::update(rig::Frame& frame, const std::vector<std::string>& lines) {
  Impl& s = *impl_;
  LiveStats st;
  if (frame.format != rig::PixelFormat::kRgb8 ||
      frame.data.size() != static_cast<std::size_t>(3 * frame.width * frame.height)) {
    return st;
  }
  cv::Mat rgb(frame.height, frame.width, CV_8UC3, frame.data.data());
  cv::Mat gray;
  cv::cvtColor(rgb, gray, cv::COLOR_RGB2GRAY);
  if (!s.need_reset && !s.prev_gray.empty() && !s.cur.empty()) {
    std::vector<cv::Point2f> next;
    std::vector<unsigned char> ok;
    std::vector<float> err;
    // Frame to frame for the guess, then from the reference frame itself: the errors of
    // successive steps would add up (0.14 px median over 8 steps on the simulated room, more
    // than an 8 mm offset's slip).
    cv::calcOpticalFlowPyrLK(s.prev_gray, gray, s.cur, next, ok, err, cv::Size(21, 21), 3);
    std::vector<unsigned char> ok_ref;
    cv::calcOpticalFlowPyrLK(
        s.ref_gray, gray, s.ref, next, ok_ref, err, cv::Size(21, 21), 1,
        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 0.001),
        cv::OPTFLOW_USE_INITIAL_FLOW);
    // Forward-backward check: a track that does not come back to where it started within
    // 0.2 px is a mistracking (an occlusion edge, a repeated texture) and is dropped.
    std::vector<cv::Point2f> back = s.ref;
    std::vector<unsigned char> ok_back;
    cv::calcOpticalFlowPyrLK(
        gray, s.ref_gray, next, back, ok_back, err, cv::Size(21, 21), 1,
        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 0.001),
        cv::OPTFLOW_USE_INITIAL_FLOW);
    std::size_t k = 0;
    for (std::size_t i = 0; i < next.size(); ++i) {
      const bool inside =
          next[i].x >= 0 && next[i].y >= 0 && next[i].x < frame.width && next[i].y < frame.height;
      if (!ok[i] || !ok_ref[i] || !ok_back[i] || !inside || cv::norm(back[i] - s.ref[i]) > 0.2) {
        continue;
      }
      s.ref[k] = s.ref[i];
      s.cur[k] = next[i];
      s.trails[k] = std::move(s.trails[i]);
      s.trails[k].push_back(next[i]);
      ++k;
    }
    s.ref.resize(k);
    s.cur.resize(k);
    s.trails.resize(k);
  }
  if (s.need_reset || s.cur.size() < 30) {
    std::vector<cv::Point2f> corners;
    cv::goodFeaturesToTrack(gray, corners, 400, 0.01, 12);
    s.ref = corners;
    s.cur = corners;
    s.ref_gray = gray;
    s.trails.assign(corners.size(), {});
    for (std::size_t i = 0; i < corners.size(); ++i) s.trails[i] = {corners[i]};
    s.need_reset = false;
  }
  s.prev_gray = gray;

  // Bearings through the lens (relcam pixels: +0.5), the robust common rotation, the slip.
  std::vector<Eigen::Vector3d> a, b;
  std::vector<std::size_t> idx;
  for (std::size_t i = 0; i < s.ref.size(); ++i) {
    const auto ra = s.lens.unproject({s.ref[i].x + 0.5, s.ref[i].y + 0.5});
    const auto rb = s.lens.unproject({s.cur[i].x + 0.5, s.cur[i].y + 0.5});
    if (!ra || !rb) continue;
    a.push_back(ra->normalized());
    b.push_back(rb->normalized());
    idx.push_back(i);
  }
  std::vector<double> slip(s.ref.size(), 0.0);
  if (a.size() >= 8) {
    std::vector<bool> use(a.size(), true);
    Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
    std::vector<double> res(a.size());
    for (int pass = 0; pass < 3; ++pass) {
      r = kabsch(a, b, use);
      for (std::size_t i = 0; i < a.size(); ++i) res[i] = (r * a[i] - b[i]).norm() * s.focal_px;
      const double cut = std::max(3 * median(res), 0.3);
      for (std::size_t i = 0; i < a.size(); ++i) use[i] = res[i] <= cut;
    }
    for (std::size_t i = 0; i < a.size(); ++i) slip[idx[i]] = res[i];
    st.tracks = a.size();
    st.parallax_median_px = median(res);
    {
      std::vector<double> sorted = res;
      std::sort(sorted.begin(), sorted.end());
      st.parallax_p90_px = sorted[sorted.size() * 9 / 10];
    }
    st.parallax_max_px = *std::max_element(res.begin(), res.end());
    st.rotation_deg = Eigen::AngleAxisd(r).angle() * 180 / std::numbers::pi;
  }

  // Draw: trails coloured by slip, then the text on a dark band.
  for (std::size_t i = 0; i < s.trails.size(); ++i) {
    const cv::Scalar colour = slip[i] < 0.5   ? cv::Scalar(0, 230, 0)
                              : slip[i] < 2.0 ? cv::Scalar(230, 230, 0)
                                              : cv::Scalar(240, 0, 0);  // RGB
    const auto& t = s.trails[i];
    for (std::size_t k = 1; k < t.size(); ++k)
      cv::line(rgb, t[k - 1], t[k], colour, 1, cv::LINE_AA);
    cv::circle(rgb, t.back(), 2, colour, -1, cv::LINE_AA);
  }
  std::vector<std::string> all = lines;
  all.insert(all.begin(),
             fmt::format("tracks {}  parallax median {:.2f} px, 90 % {:.2f} px, max {:.1f} px  "
                         "(rotation {:.2f} deg since the sweep's start)",
                         st.tracks, st.parallax_median_px, st.parallax_p90_px, st.parallax_max_px,
                         st.rotation_deg));
  const int line_h = 16;
  cv::rectangle(rgb, cv::Rect(0, 0, frame.width, line_h * static_cast<int>(all.size()) + 6),
                cv::Scalar(0, 0, 0), cv::FILLED);
  for (std::size_t i = 0; i < all.size(); ++i) {
    cv::putText(rgb, all[i], cv::Point(4, line_h * static_cast<int>(i + 1)),
                cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  }
  return st;
}

Expected<void> decodeToRgb(rig::Frame& frame) {
  if (frame.format == rig::PixelFormat::kRgb8) return {};
  if (frame.format != rig::PixelFormat::kMjpeg) {
    return fail(ErrorCode::kUnsupported, fmt::format("live: frames in {} are not shown",
                                                     rig::pixelFormatName(frame.format)));
  }
  cv::Mat bgr;
  if (!frame.data.empty()) {
    const cv::Mat jpeg(1, static_cast<int>(frame.data.size()), CV_8UC1, frame.data.data());
    bgr = cv::imdecode(jpeg, cv::IMREAD_COLOR);
  }
  if (bgr.empty() || bgr.cols != frame.width || bgr.rows != frame.height) {
    return fail(ErrorCode::kCorrupt, fmt::format("live: frame {} is not a {}x{} JPEG",
                                                 frame.sequence, frame.width, frame.height));
  }
  cv::cvtColor(bgr, bgr, cv::COLOR_BGR2RGB);
  frame.data.assign(bgr.data, bgr.data + bgr.total() * 3);
  frame.format = rig::PixelFormat::kRgb8;
  return {};
}

std::vector<std::string> wrapText(const std::string& text, std::size_t width) {
  std::vector<std::string> out;
  std::string line, word;
  auto flush_word = [&] {
    if (word.empty()) return;
    if (!line.empty() && line.size() + 1 + word.size() > width) {
      out.push_back(line);
      line.clear();
    }
    line += (line.empty() ? "" : " ") + word;
    word.clear();
  };
  for (const char ch : text) {
    if (ch == ' ' || ch == '\n') {
      flush_word();
      if (ch == '\n' && !line.empty()) {
        out.push_back(line);
        line.clear();
      }
    } else {
      word += ch;
    }
  }
  flush_word();
  if (!line.empty()) out.push_back(line);
  return out;
}

namespace {

struct Keys {
  bool quit = false;
  bool reset = false;
};

void onKey(GLFWwindow* w, int key, int /*scancode*/, int action, int /*mods*/) {
  if (action != GLFW_PRESS) return;
  auto* k = static_cast<Keys*>(glfwGetWindowUserPointer(w));
  if (key == GLFW_KEY_ESCAPE || key == GLFW_KEY_Q) k->quit = true;
  if (key == GLFW_KEY_R) k->reset = true;
}

}  // namespace

Expected<void> runLiveView(rig::Mount& mount, rig::Camera& camera, rig::Clock& clock,
                           const LiveViewOptions& opt) {
  const rig::CameraInfo info = camera.info();
  if (info.width <= 0 || info.height <= 0) {
    return fail(ErrorCode::kInvalidArgument, "live: the camera reports no image size");
  }
  if (!glfwInit()) {
    return fail(ErrorCode::kUnsupported,
                "GLFW could not start (no display? run under xvfb-run for a headless try)");
  }
  glfwWindowHint(GLFW_RESIZABLE, GLFW_FALSE);
  GLFWwindow* win =
      glfwCreateWindow(info.width, info.height, "relcam-calib live", nullptr, nullptr);
  if (!win) {
    glfwTerminate();
    return fail(ErrorCode::kUnsupported, "GLFW could not open a window");
  }
  glfwMakeContextCurrent(win);
  Keys keys;
  glfwSetWindowUserPointer(win, &keys);
  glfwSetKeyCallback(win, onKey);
  auto done = [&](Expected<void> r) {
    glfwDestroyWindow(win);
    glfwTerminate();
    return r;
  };
  if (auto c = mount.connect(); !c) return done(std::unexpected(c.error()));
  if (auto c = camera.open(); !c) return done(std::unexpected(c.error()));
  const lens::Lens l = opt.calibration ? opt.calibration->lens : opt.nominal_lens;
  LiveTracker tracker(l);
  std::vector<std::string> advice;
  if (opt.calibration) {
    advice = wrapText(plateAdvice(*opt.calibration, opt.threshold_mm),
                      static_cast<std::size_t>(std::max(40, info.width / 7)));
  } else {
    advice = wrapText("no calibration (--calibration): " + opt.nominal_lens_note,
                      static_cast<std::size_t>(std::max(40, info.width / 7)));
  }
  const double centre = 0;
  double pan = centre - opt.sweep_deg, dir = 1;
  std::vector<std::uint8_t> flipped;
  Expected<void> result;
  for (int n = 0; !glfwWindowShouldClose(win) && !keys.quit; ++n) {
    if (opt.max_frames > 0 && n >= opt.max_frames) break;
    glfwPollEvents();
    if (keys.reset) {
      tracker.reset();
      keys.reset = false;
    }
    auto moved = mount.moveTo({pan, opt.tilt_deg, {}});
    if (!moved) {
      result = std::unexpected(moved.error());
      break;
    }
    auto frame = camera.capture(clock.now());
    if (!frame) {
      result = std::unexpected(frame.error());
      break;
    }
    if (auto d = decodeToRgb(*frame); !d) {
      result = d;
      break;
    }
    std::vector<std::string> lines = {fmt::format(
        "pan {:+.1f} tilt {:+.1f}  (R: new tracks, Q: quit)", moved->pan_deg, moved->tilt_deg)};
    lines.insert(lines.end(), advice.begin(), advice.end());
    const LiveStats st = tracker.update(*frame, lines);
    if (opt.progress && n % 10 == 0) {
      opt.progress(
          fmt::format("frame {}: pan {:+.1f}, {} tracks, parallax median {:.2f} px, "
                      "max {:.2f} px",
                      n, moved->pan_deg, st.tracks, st.parallax_median_px, st.parallax_max_px));
    }
    // Draw the frame (rows bottom first for GL).
    const std::size_t row = static_cast<std::size_t>(3 * frame->width);
    flipped.resize(frame->data.size());
    for (int y = 0; y < frame->height; ++y) {
      std::copy_n(frame->data.begin() + static_cast<std::ptrdiff_t>(row) * y, row,
                  flipped.begin() + static_cast<std::ptrdiff_t>(row) * (frame->height - 1 - y));
    }
    glViewport(0, 0, frame->width, frame->height);
    glClear(GL_COLOR_BUFFER_BIT);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glRasterPos2f(-1.f, -1.f);
    glDrawPixels(frame->width, frame->height, GL_RGB, GL_UNSIGNED_BYTE, flipped.data());
    const bool last = opt.max_frames > 0 && n + 1 >= opt.max_frames;
    if (last && !opt.screenshot.empty()) {
      std::vector<std::uint8_t> px(flipped.size());
      glReadBuffer(GL_BACK);
      glPixelStorei(GL_PACK_ALIGNMENT, 1);
      glReadPixels(0, 0, frame->width, frame->height, GL_RGB, GL_UNSIGNED_BYTE, px.data());
      cv::Mat img(frame->height, frame->width, CV_8UC3, px.data());
      cv::Mat out;
      cv::flip(img, out, 0);
      cv::cvtColor(out, out, cv::COLOR_RGB2BGR);
      std::vector<std::uint8_t> png;
      cv::imencode(".png", out, png);
      if (auto w = writeFileAtomic(opt.screenshot, std::string(png.begin(), png.end())); !w) {
        result = w;
      }
    }
    glfwSwapBuffers(win);
    pan += dir * opt.step_deg;
    if (pan > centre + opt.sweep_deg || pan < centre - opt.sweep_deg) {
      dir = -dir;
      pan += 2 * dir * opt.step_deg;
      tracker.reset();  // a new sweep: tracks from its start
    }
  }
  camera.close();
  return done(result);
}

}  // namespace relcam::calib
