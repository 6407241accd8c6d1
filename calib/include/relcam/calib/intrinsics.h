#pragma once
// Lens intrinsics from images of a chessboard (issue 5, docs/calib.md "Intrinsics"): OpenCV
// finds the board's inner corners (findChessboardCornersSB, sub-pixel), OpenCV's closed-form
// calibration (Zhang's method; cv::fisheye for the fisheye model) gives a start, and Ceres
// refines the lens of common/lens.h jointly with one pose per view under a robust loss. Each
// lens parameter is reported with its standard deviation (the marginal covariance with the
// poses eliminated), and the findings a user can act on: too few views, corners that never
// reach the image's edges (distortion there is extrapolated), views all facing the camera
// (focal length and distance trade off), a view that fits much worse than the rest.
//
// Frames: the board frame has its origin at the first inner corner, x along a row of corners,
// y down the columns, z into the board; corner (i, j) (i along x, 0 <= i < cols) is at
// (i s, j s, 0) mm for square size s. A view's pose maps board points into the camera frame of
// common/lens.h (x forward, y left, z up): p_cam = board_to_camera p + t_mm.
// Pixels are relcam's (common/lens.h: pixel (i, j)'s centre at (i + 0.5, j + 0.5)); OpenCV's
// corner positions (centres at integers) are shifted by half a pixel on the way in.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "relcam/calib/rig_calibration.h"
#include "relcam/common/error.h"
#include "relcam/common/lens.h"

namespace relcam::calib {

/// A printed board: a chessboard, or a ChArUco board (a chessboard with an ArUco marker in
/// each white square, so that every corner is identified and a board partly out of the frame,
/// or partly hidden, still gives its visible corners). Both are described by their inner
/// corners: a ChArUco board of (cols + 1) x (rows + 1) squares, as OpenCV's
/// CharucoBoard::create(cols + 1, rows + 1, ...), whose corner id k is corner
/// (k mod cols, k div cols) here.
struct BoardSpec {
  enum class Kind { kChessboard, kCharuco };
  Kind kind = Kind::kChessboard;
  int cols = 9;  ///< inner corners along a row (x)
  int rows = 6;  ///< inner corners down a column (y)
  double square_mm = 25.0;
  /// ChArUco: the markers' side (mm; 0 = 0.6 of the square's) and OpenCV's dictionary name.
  double marker_mm = 0;
  std::string dictionary = "DICT_5X5_100";
  /// Corner i + cols j in the board frame (mm).
  [[nodiscard]] Eigen::Vector3d corner(int i, int j) const {
    return {i * square_mm, j * square_mm, 0};
  }
  [[nodiscard]] int count() const { return cols * rows; }
};

/// An 8-bit grey image, rows top first.
struct GrayImage {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> pixels;
};

/// Reads an image file as grey (any format OpenCV's imgcodecs reads).
[[nodiscard]] Expected<GrayImage> readGray(const std::filesystem::path& path);
/// Writes a grey image as PNG, atomically.
[[nodiscard]] Expected<void> writeGrayPng(const std::filesystem::path& path, const GrayImage& img);

/// The board's inner corners in `img` (cols x rows, in OpenCV's order: row by row, a 180 degree
/// relabelling between views is harmless), sub-pixel, in relcam pixels; nullopt when the whole
/// board is not found.
[[nodiscard]] std::optional<std::vector<Eigen::Vector2d>> detectChessboard(const GrayImage& img,
                                                                           const BoardSpec& board);

/// One image's detected corners.
struct BoardView {
  std::string name;  ///< for messages (the file name)
  std::vector<Eigen::Vector2d> corners;
  /// Which corner each one is (i + cols j); empty: every corner of the board, in order.
  std::vector<int> ids;
};

/// The ChArUco board's identified inner corners in `img`, sub-pixel (OpenCV's aruco marker
/// detection, then interpolateCornersCharuco from the markers' local homographies), in relcam
/// pixels; nullopt when fewer than `min_corners` are found, or the spec names no known
/// dictionary, or the board has more markers than the dictionary.
[[nodiscard]] std::optional<BoardView> detectCharuco(const GrayImage& img, const BoardSpec& board,
                                                     int min_corners = 8);
/// The board of either kind in `img` (detectChessboard: the whole board, or detectCharuco).
[[nodiscard]] std::optional<BoardView> detectBoard(const GrayImage& img, const BoardSpec& board);
/// Why a ChArUco spec cannot be used (an unknown dictionary, too many markers for it, markers
/// not smaller than the squares), or empty.
[[nodiscard]] std::string charucoSpecError(const BoardSpec& board);

struct IntrinsicsOptions {
  lens::Lens::Model model = lens::Lens::Model::kBrownConrady;
  /// Free lens parameters in fromArray order; empty = defaultLensFree(model) (k3 and, for the
  /// fisheye, k4 held at 0).
  std::vector<bool> lens_free;
  double huber_px = 1.0;
  /// The fisheye's starting field of view (degrees across the image width) when OpenCV's
  /// fisheye calibration does not converge.
  double fisheye_fov_deg = 180.0;
  int max_iterations = 200;
  int threads = 2;
  /// Progress lines (stderr in the tool); may be empty.
  std::function<void(const std::string&)> progress;
};

struct ViewFit {
  std::string name;
  double rms_px = 0;
  double max_px = 0;
  Eigen::Matrix3d board_to_camera = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t_mm = Eigen::Vector3d::Zero();
  /// Angle between the board's normal and the optical axis (degrees).
  double tilt_deg = 0;
};

struct IntrinsicsCalibration {
  int width = 0;
  int height = 0;
  lens::Lens lens;
  std::array<double, kMaxLensParams> lens_std{};  ///< fromArray order; 0 where fixed
  std::vector<bool> lens_free;
  double rms_px = 0;
  double median_px = 0;
  double max_px = 0;
  std::size_t corners = 0;
  std::vector<ViewFit> views;
  /// Fraction of an 8 x 6 grid of image cells in which some view put a corner.
  double coverage = 0;
  bool covariance_ok = false;
  /// Lens parameters the data did not determine (as RigCalibration::unobservable).
  std::vector<std::string> unobservable;
  std::vector<std::string> diagnostics;
  double solve_seconds = 0;
};

/// Calibrates the lens from the views of one board in images of `width` x `height`. Fails
/// (kInvalidArgument) with fewer than three views, a view without ids whose corner count is not
/// the board's, or a view with ids out of range, repeated, or fewer than 6 corners.
[[nodiscard]] Expected<IntrinsicsCalibration> calibrateIntrinsics(
    int width, int height, const BoardSpec& board, const std::vector<BoardView>& views,
    const IntrinsicsOptions& options);

/// The calibration file's form of an intrinsics calibration (calibration_file.h): the lens
/// with its deviations, the nominal head with every kinematic parameter held, the board fit's
/// residuals (observations = corners, shots = views) and the diagnostics. relcam-calib rig
/// --intrinsics starts from (and holds) this lens.
[[nodiscard]] RigCalibration asRigCalibration(const IntrinsicsCalibration& cal);

/// A simulated view of the board for tests and the demo: the lens renders a board (a ChArUco
/// board's markers from OpenCV's own drawing of it) with a white margin of one square on a
/// mid-grey background, antialiased (16 samples a pixel, n-rooks),
/// with Gaussian noise of `noise` grey levels (seeded).
struct BoardPose {
  Eigen::Matrix3d board_to_camera = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t_mm = Eigen::Vector3d::Zero();
};
[[nodiscard]] GrayImage renderBoard(const lens::Lens& lens, int width, int height,
                                    const BoardSpec& board, const BoardPose& pose,
                                    double noise = 1.0, std::uint64_t seed = 1);
/// `count` poses that a careful user would take: the board filling a third to a half of the
/// frame, in the centre and towards each edge and corner, tilted up to about 40 degrees from facing
/// the camera, within 50 degrees of the optical axis, every corner inside the image (checked
/// through the lens).
[[nodiscard]] std::vector<BoardPose> boardPoses(const lens::Lens& lens, int width, int height,
                                                const BoardSpec& board, int count,
                                                std::uint64_t seed = 1);
/// The lens relcam-calib simulate-board renders with (and the tests calibrate): Brown-Conrady
/// of `fov_deg` (0 = 70) with k1 -0.12, k2 0.03, p1 5e-4, p2 -3e-4, fy 0.2 % above fx and the
/// principal point (4.3, -2.7) px off centre; or an equidistant fisheye of `fov_deg` (0 = 160)
/// with k1 -0.01, k2 0.002, centre (3.2, -2.1) px off.
[[nodiscard]] lens::Lens exampleBoardLens(lens::Lens::Model model, int width, int height,
                                          double fov_deg = 0);
/// The true pixel of each corner of `board` in `pose` (nullopt where the lens refuses it).
[[nodiscard]] std::vector<std::optional<Eigen::Vector2d>> projectBoard(const lens::Lens& lens,
                                                                       const BoardSpec& board,
                                                                       const BoardPose& pose);

}  // namespace relcam::calib
