// ChArUco boards (calib/intrinsics.h): OpenCV 4.6's aruco module detects the markers and
// interpolates the chessboard corners between them; the ids say which corner each one is.
#include "charuco.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <opencv2/aruco.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <utility>

namespace relcam::calib {
namespace {

/// OpenCV's predefined dictionaries by name.
std::optional<cv::aruco::PREDEFINED_DICTIONARY_NAME> dictionaryByName(const std::string& name) {
  using D = cv::aruco::PREDEFINED_DICTIONARY_NAME;
  static const std::array<std::pair<const char*, D>, 17> kNames = {{
      {"DICT_4X4_50", D::DICT_4X4_50},
      {"DICT_4X4_100", D::DICT_4X4_100},
      {"DICT_4X4_250", D::DICT_4X4_250},
      {"DICT_4X4_1000", D::DICT_4X4_1000},
      {"DICT_5X5_50", D::DICT_5X5_50},
      {"DICT_5X5_100", D::DICT_5X5_100},
      {"DICT_5X5_250", D::DICT_5X5_250},
      {"DICT_5X5_1000", D::DICT_5X5_1000},
      {"DICT_6X6_50", D::DICT_6X6_50},
      {"DICT_6X6_100", D::DICT_6X6_100},
      {"DICT_6X6_250", D::DICT_6X6_250},
      {"DICT_6X6_1000", D::DICT_6X6_1000},
      {"DICT_7X7_50", D::DICT_7X7_50},
      {"DICT_7X7_100", D::DICT_7X7_100},
      {"DICT_7X7_250", D::DICT_7X7_250},
      {"DICT_7X7_1000", D::DICT_7X7_1000},
      {"DICT_ARUCO_ORIGINAL", D::DICT_ARUCO_ORIGINAL},
  }};
  for (const auto& [n, d] : kNames) {
    if (name == n) return d;
  }
  return std::nullopt;
}

double markerMm(const BoardSpec& b) { return b.marker_mm > 0 ? b.marker_mm : 0.6 * b.square_mm; }

int markerCount(const BoardSpec& b) { return (b.cols + 1) * (b.rows + 1) / 2; }

}  // namespace

std::string charucoSpecError(const BoardSpec& b) {
  if (b.cols < 2 || b.rows < 2 || !(b.square_mm > 0)) {
    return fmt::format("a {}x{} board of {} mm squares has no inner corners to calibrate with",
                       b.cols, b.rows, b.square_mm);
  }
  const auto d = dictionaryByName(b.dictionary);
  if (!d) {
    return fmt::format(
        "unknown ArUco dictionary \"{}\" (OpenCV's names: DICT_4X4_50 ... DICT_7X7_1000, "
        "DICT_ARUCO_ORIGINAL)",
        b.dictionary);
  }
  const int size = cv::aruco::getPredefinedDictionary(*d)->bytesList.rows;
  if (markerCount(b) > size) {
    return fmt::format("a board of {}x{} squares has {} markers, more than {}'s {}", b.cols + 1,
                       b.rows + 1, markerCount(b), b.dictionary, size);
  }
  if (b.marker_mm < 0) {
    return fmt::format("the markers' side ({} mm) is negative", b.marker_mm);
  }
  if (!(markerMm(b) < b.square_mm)) {
    return fmt::format("the markers ({} mm) must be smaller than the squares ({} mm)", markerMm(b),
                       b.square_mm);
  }
  return {};
}

namespace detail {

cv::Ptr<cv::aruco::CharucoBoard> charucoBoard(const BoardSpec& b) {
  if (!charucoSpecError(b).empty()) return {};
  return cv::aruco::CharucoBoard::create(
      b.cols + 1, b.rows + 1, static_cast<float>(b.square_mm), static_cast<float>(markerMm(b)),
      cv::aruco::getPredefinedDictionary(*dictionaryByName(b.dictionary)));
}

cv::Mat charucoImage(const BoardSpec& b, int px_per_square) {
  const auto board = charucoBoard(b);
  if (!board || px_per_square < 8) return {};
  cv::Mat img;
  board->draw(cv::Size((b.cols + 1) * px_per_square, (b.rows + 1) * px_per_square), img, 0, 1);
  return img;
}

cv::Mat saddleImage(const cv::Mat& m) {
  cv::Mat smooth;
  try {
    m.convertTo(smooth, CV_32F);
    cv::GaussianBlur(smooth, smooth, cv::Size(0, 0), 1.0);
  } catch (const cv::Exception&) {
    return {};
  }
  return smooth;
}

bool refineSaddles(const cv::Mat& smooth, std::vector<cv::Point2f>& corners, int win) {
  if (corners.empty()) return true;
  if (smooth.empty()) return false;
  try {
    cv::cornerSubPix(smooth, corners, cv::Size(win, win), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 100, 1e-4));
  } catch (const cv::Exception&) {
    return false;
  }
  return true;
}

}  // namespace detail

std::optional<BoardView> detectCharuco(const GrayImage& img, const BoardSpec& b, int min_corners) {
  if (!detail::validGray(img)) return std::nullopt;
  const auto board = detail::charucoBoard(b);
  if (!board) return std::nullopt;
  const cv::Mat m = detail::asMat(img);
  std::vector<std::vector<cv::Point2f>> marker_corners;
  std::vector<int> marker_ids;
  const auto params = cv::aruco::DetectorParameters::create();
  params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;
  params->adaptiveThreshWinSizeMax = 53;
  params->adaptiveThreshWinSizeStep = 5;
  params->perspectiveRemovePixelPerCell = 8;
  std::vector<cv::Point2f> corners;
  std::vector<int> ids;
  try {
    cv::aruco::detectMarkers(m, board->dictionary, marker_corners, marker_ids, params);
    if (marker_ids.empty()) return std::nullopt;
    cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, m, board, corners, ids);
  } catch (const cv::Exception&) {
    return std::nullopt;
  }
  if (static_cast<int>(ids.size()) < min_corners) return std::nullopt;
  // OpenCV refines the interpolated corners to 0.1 px only (its default DetectorParameters):
  // each is refined again as the chessboard's are, in its own window inside the four squares
  // around it, clear of their markers: (1 - marker / square) / 2 of the local square, which
  // its nearest identified neighbour sets, or for a corner without one the median of the
  // others' (left unrefined, OpenCV's estimate is half a pixel off on each axis).
  const double margin = 0.5 * (1 - markerMm(b) / b.square_mm);
  std::vector<double> side(ids.size(), 0.0);
  std::vector<double> known;
  for (std::size_t a = 0; a < ids.size(); ++a) {
    double s = 1e300;
    for (std::size_t c = 0; c < ids.size(); ++c) {
      const int d = std::abs(ids[c] - ids[a]);
      const bool row_neighbour = d == 1 && ids[c] / b.cols == ids[a] / b.cols;
      if (row_neighbour || d == b.cols) {
        s = std::min(s, static_cast<double>(cv::norm(corners[a] - corners[c])));
      }
    }
    if (s < 1e300) {
      side[a] = s;
      known.push_back(s);
    }
  }
  if (known.empty()) return std::nullopt;
  std::nth_element(known.begin(), known.begin() + static_cast<std::ptrdiff_t>(known.size() / 2),
                   known.end());
  const double typical = known[known.size() / 2];
  // A corner whose window (and the smoothing's reach) would leave the image, or that the
  // refinement moves by more than its window, is dropped.
  std::vector<char> keep(ids.size(), 0);
  const cv::Mat smooth = detail::saddleImage(m);
  for (std::size_t a = 0; a < ids.size(); ++a) {
    std::vector<cv::Point2f> one{corners[a]};
    const double s = side[a] > 0 ? side[a] : typical;
    const int win = std::clamp(static_cast<int>(margin * s - 2), 2, 15);
    const float reach = static_cast<float>(win + 4);
    if (one[0].x < reach || one[0].y < reach || one[0].x > static_cast<float>(m.cols) - reach ||
        one[0].y > static_cast<float>(m.rows) - reach) {
      continue;
    }
    if (!detail::refineSaddles(smooth, one, win)) return std::nullopt;
    if (cv::norm(one[0] - corners[a]) > win) continue;
    corners[a] = one[0];
    keep[a] = 1;
  }
  BoardView v;
  std::set<int> seen;
  for (std::size_t k = 0; k < ids.size(); ++k) {
    if (!keep[k] || ids[k] < 0 || ids[k] >= b.count() || !seen.insert(ids[k]).second) continue;
    // OpenCV's pixel centres are at integers, relcam's at + 0.5.
    v.corners.emplace_back(corners[k].x + 0.5, corners[k].y + 0.5);
    v.ids.push_back(ids[k]);
  }
  if (static_cast<int>(v.ids.size()) < min_corners) return std::nullopt;
  return v;
}

std::optional<BoardView> detectBoard(const GrayImage& img, const BoardSpec& b) {
  if (b.kind == BoardSpec::Kind::kCharuco) return detectCharuco(img, b);
  auto c = detectChessboard(img, b);
  if (!c) return std::nullopt;
  BoardView v;
  v.corners = std::move(*c);
  return v;
}

}  // namespace relcam::calib
