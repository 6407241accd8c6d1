#include "relcam/calib/features.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "sift_features.h"

namespace relcam::calib {

Expected<CalibrationInput> imageObservations(const std::filesystem::path& dir,
                                             const rig::CaptureSet& set, const lens::Lens& nominal,
                                             const FeatureOptions& opt, FeatureStats* stats) {
  auto say = [&](const std::string& s) {
    if (opt.progress) opt.progress(s);
  };
  CalibrationInput in;
  const std::size_t n = set.shots.size();
  std::vector<std::vector<Eigen::Vector2d>> kps(n);
  std::vector<cv::Mat> desc(n);
  std::vector<rig::CameraPose> poses(n);
  const rig::Kinematics identity;
  auto sift = cv::SIFT::create(opt.max_features);
  FeatureStats st;
  for (std::size_t i = 0; i < n; ++i) {
    const auto& shot = set.shots[i];
    in.shots.push_back({shot.commanded.pan_deg, shot.commanded.tilt_deg});
    poses[i] = rig::cameraPose(identity, shot.commanded.pan_deg, shot.commanded.tilt_deg);
    const cv::Mat img = cv::imread((dir / shot.file).string(), cv::IMREAD_GRAYSCALE);
    if (img.empty()) {
      return fail(ErrorCode::kIo,
                  fmt::format("{}: cannot decode the image", (dir / shot.file).string()));
    }
    if (i == 0) {
      in.width = img.cols;
      in.height = img.rows;
    } else if (img.cols != in.width || img.rows != in.height) {
      return fail(ErrorCode::kCorrupt,
                  fmt::format("{}: {} x {}, the first shot is {} x {}", shot.file, img.cols,
                              img.rows, in.width, in.height));
    }
    // Positions in relcam's convention, SIFT's 1/4 px bias corrected (sift_features.h).
    detail::SiftKeypoints k = detail::detectSift(*sift, img);
    kps[i] = std::move(k.px);
    desc[i] = std::move(k.descriptors);
    st.keypoints += kps[i].size();
  }
  say(fmt::format("features: {} SIFT keypoints in {} shots", st.keypoints, n));
  std::vector<std::size_t> offset(n + 1, 0);
  for (std::size_t i = 0; i < n; ++i) offset[i + 1] = offset[i] + kps[i].size();
  detail::UnionFind uf(offset[n]);
  // Half the diagonal field of view, from the nominal lens.
  const auto corner = nominal.unproject(Eigen::Vector2d(0, 0));
  const double half_diag = corner ? std::acos(std::clamp(corner->x(), -1.0, 1.0)) : 0.5;
  cv::BFMatcher matcher(cv::NORM_L2);
  for (std::size_t a = 0; a < n; ++a) {
    for (std::size_t b = a + 1; b < n; ++b) {
      const Eigen::Vector3d xa = poses[a].camera_to_world.col(0);
      const Eigen::Vector3d xb = poses[b].camera_to_world.col(0);
      if (std::acos(std::clamp(xa.dot(xb), -1.0, 1.0)) > 1.6 * half_diag) continue;
      if (desc[a].empty() || desc[b].empty()) continue;
      ++st.pairs;
      std::vector<std::vector<cv::DMatch>> knn;
      matcher.knnMatch(desc[a], desc[b], knn, 2);
      std::vector<std::pair<std::size_t, std::size_t>> cand;
      std::vector<cv::Point2f> pa, pb;
      for (const auto& m : knn) {
        if (m.size() < 2 || !(m[0].distance < opt.ratio * m[1].distance)) continue;
        const auto ia = static_cast<std::size_t>(m[0].queryIdx);
        const auto ib = static_cast<std::size_t>(m[0].trainIdx);
        const auto ray = nominal.unproject(kps[a][ia]);
        if (!ray) continue;
        const Eigen::Vector3d cam_b =
            poses[b].camera_to_world.transpose() * (poses[a].camera_to_world * *ray);
        const auto pred = nominal.project(cam_b);
        if (!pred || (*pred - kps[b][ib]).norm() > opt.predict_px) continue;
        cand.emplace_back(ia, ib);
        pa.emplace_back(static_cast<float>(kps[a][ia].x()), static_cast<float>(kps[a][ia].y()));
        pb.emplace_back(static_cast<float>(kps[b][ib].x()), static_cast<float>(kps[b][ib].y()));
      }
      // A turning camera maps one image onto the other by a homography (up to the distortion
      // and the small parallax): RANSAC rejects the mismatches of repeated texture.
      if (cand.size() < opt.min_pair_matches) continue;
      std::vector<unsigned char> inlier;
      const cv::Mat h = cv::findHomography(pa, pb, cv::RANSAC, opt.ransac_px, inlier, 2000, 0.999);
      if (h.empty()) continue;
      std::size_t kept = 0;
      for (std::size_t i = 0; i < cand.size(); ++i) kept += inlier[i] != 0 ? 1 : 0;
      if (kept < opt.min_pair_matches) continue;
      for (std::size_t i = 0; i < cand.size(); ++i) {
        if (inlier[i] == 0) continue;
        uf.join(offset[a] + cand[i].first, offset[b] + cand[i].second);
        ++st.matches;
      }
    }
  }
  // Tracks: the union-find roots of matched keypoints.
  std::map<std::size_t, std::vector<std::pair<std::size_t, std::size_t>>> groups;
  for (std::size_t s = 0; s < n; ++s) {
    for (std::size_t k = 0; k < kps[s].size(); ++k) {
      const std::size_t id = offset[s] + k;
      groups[uf.find(id)].emplace_back(s, k);  // singletons are dropped below
    }
  }
  for (const auto& [root, members] : groups) {
    if (members.size() < 2) continue;
    std::vector<std::size_t> shots;
    for (const auto& m : members) shots.push_back(m.first);
    std::sort(shots.begin(), shots.end());
    if (std::adjacent_find(shots.begin(), shots.end()) != shots.end()) {
      ++st.conflicting_tracks;
      continue;
    }
    const std::size_t track = in.track_count++;
    for (const auto& [s, k] : members) in.observations.push_back({s, track, kps[s][k]});
  }
  st.tracks = in.track_count;
  say(
      fmt::format("features: {} pairs, {} matches, {} tracks ({} dropped: two keypoints in one "
                  "shot), {} observations",
                  st.pairs, st.matches, st.tracks, st.conflicting_tracks, in.observations.size()));
  if (stats) *stats = st;
  return in;
}

}  // namespace relcam::calib
