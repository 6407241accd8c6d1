#include "relcam/calib/synthetic.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace relcam::calib {

SyntheticCapture synthesizeObservations(const rig::SimScene& scene,
                                        const std::vector<rig::MountPose>& axes,
                                        const SyntheticOptions& opt,
                                        const std::vector<rig::MountPose>& true_axes) {
  SyntheticCapture out;
  const rig::SceneOptions& so = scene.options();
  out.input.width = so.width;
  out.input.height = so.height;
  for (const auto& a : axes) out.input.shots.push_back({a.pan_deg, a.tilt_deg});

  std::mt19937_64 rng(opt.seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  // Directions uniform on the sphere.
  for (std::size_t i = 0; i < opt.points; ++i) {
    Eigen::Vector3d d(gauss(rng), gauss(rng), gauss(rng));
    if (d.norm() < 1e-9) continue;
    d.normalize();
    const auto hit = so.near.intersect(Eigen::Vector3d::Zero(), d);
    if (hit && hit->t < opt.max_near_mm) {
      const Eigen::Vector3d x = hit->t * d / kPointUnitMm;
      out.points.emplace_back(x.x(), x.y(), x.z(), 1.0);
      ++out.near_tracks;
    } else {
      out.points.emplace_back(d.x(), d.y(), d.z(), 0.0);
    }
  }
  out.input.track_count = out.points.size();

  std::vector<rig::CameraPose> poses;
  for (std::size_t s = 0; s < axes.size(); ++s) {
    poses.push_back(scene.pose(s < true_axes.size() ? true_axes[s] : axes[s]));
  }
  std::vector<int> seen(out.points.size(), 0);
  for (std::size_t s = 0; s < axes.size(); ++s) {
    const rig::CameraPose& p = poses[s];
    for (std::size_t t = 0; t < out.points.size(); ++t) {
      const Eigen::Vector4d& x = out.points[t];
      Eigen::Vector3d dir;
      double dist = std::numeric_limits<double>::infinity();
      if (x[3] > 0) {
        dir = kPointUnitMm * x.head<3>() - p.centre_mm;
        dist = dir.norm();
        dir /= dist;
      } else {
        dir = x.head<3>();
      }
      const Eigen::Vector3d cam = p.camera_to_world.transpose() * dir;
      const auto px = so.lens.project(cam);
      if (!px || px->x() < 0 || px->y() < 0 || px->x() >= so.width || px->y() >= so.height) {
        continue;
      }
      const auto hit = so.near.intersect(p.centre_mm, dir);
      if (hit && hit->t < dist - 1.0) continue;  // hidden (or, for a direction, blocked)
      Observation o;
      o.shot = s;
      o.track = t;
      o.pixel = *px + opt.pixel_sigma * Eigen::Vector2d(gauss(rng), gauss(rng));
      out.input.observations.push_back(o);
      ++seen[t];
    }
  }
  // Range references: the nearest near tracks seen in at least three shots.
  std::vector<std::size_t> cand;
  for (std::size_t t = 0; t < out.points.size(); ++t) {
    if (out.points[t][3] > 0 && seen[t] >= 3) cand.push_back(t);
  }
  std::sort(cand.begin(), cand.end(), [&](std::size_t a, std::size_t b) {
    return out.points[a].head<3>().norm() < out.points[b].head<3>().norm();
  });
  for (std::size_t i = 0; i < cand.size() && i < opt.range_references; ++i) {
    const std::size_t t = cand[i];
    RangeReference r;
    r.track = t;
    r.distance_mm = kPointUnitMm * out.points[t].head<3>().norm() + opt.range_sigma_mm * gauss(rng);
    r.sigma_mm = opt.range_sigma_mm;
    out.input.ranges.push_back(r);
  }
  return out;
}

}  // namespace relcam::calib
