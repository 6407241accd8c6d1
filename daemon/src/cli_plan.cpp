#include "cli_plan.h"

#include <fmt/format.h>
#include <fmt/ostream.h>

#include <charconv>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <optional>
#include <ostream>
#include <sstream>
#include <vector>

#include "cli_view.h"
#include "data_dirs.h"
#include "relcam/common/atomic_file.h"
#include "relcam/daemon/job.h"
#include "relcam/render/image.h"
#include "relcam/render/keyframes.h"
#include "relcam/render/validity.h"
#include "relcam/render/visibility.h"
#include "relcam/rig/capture_plan.h"
#include "relcam/rig/rig_config.h"

namespace relcam::cli::detail {

namespace {

/// The mask as a PNG: white where a shot is needed.
Expected<void> writeMaskPng(const std::string& path, const SphereMask& m) {
  render::Image img(m.width(), m.height());
  for (int j = 0; j < m.height(); ++j) {
    for (int i = 0; i < m.width(); ++i) {
      const float v = m.cell(i, j) ? 1.0f : 0.0f;
      float* p = img.px(i, j);
      p[0] = p[1] = p[2] = v;
      p[3] = 1.0f;
    }
  }
  return render::writePng(path, img);
}

}  // namespace

CLI::App* addPlanCommand(CLI::App& app, PlanOptions& o) {
  CLI::App* p = app.add_subcommand(
      "plan",
      "Plan the capture a render needs: the source directions its frames sample, the shots that "
      "cover them, the capture time and the panorama resolution (docs/planning.md). Takes the "
      "render options (no panorama). Angles in degrees.");
  p->add_option("JOB", o.job,
                "a job file (docs/jobs.md): plan for its frames instead of the render options");
  o.metric.add(*p);
  p->add_option("--axis", o.axis, "YAW,PITCH: the metric's axis in the scene (default 0,0)");
  p->add_option("--boost", o.boost, "BETA,YAW,PITCH: the observer's own velocity (|BETA| < 1)");
  p->add_option("--camera", o.camera, "pinhole | equirect | fisheye (default pinhole)");
  p->add_option("--fov-deg", o.fov_deg, "horizontal field of view, degrees (default 90)");
  p->add_option("--size", o.size, "WxH pixels (default 1280x720)");
  p->add_option("--look", o.look, "YAW,PITCH[,ROLL]: camera orientation (default 0,0,0)");
  p->add_option("--budget-px", o.budget_px, "geometric error budget, output pixels (0.05)");
  p->add_option("--filter", o.filter,
                "the render's filter (as render; default bilinear; not with a JOB, whose frames "
                "carry theirs): ssN with N >= 3 needs twice the panorama width");
  p->add_option("--frames", o.frames, "sequence length (0: one frame)")
      ->check(CLI::Range(0, 100000));
  p->add_option("--keyframe", o.keyframe, "sequence keyframes NAME=VALUE@T,... (as render)");
  p->add_option("--lens-hfov", o.lens_hfov_deg,
                "capture lens horizontal field, deg (the --rig camera's, else 60)")
      ->check(CLI::Range(1.0, 179.0));
  p->add_option("--lens-vfov", o.lens_vfov_deg,
                "capture lens vertical field, deg (the --rig camera's, else 45)")
      ->check(CLI::Range(1.0, 179.0));
  p->add_option("--lens-width", o.lens_width_px,
                "capture lens pixels across (the --rig camera's): the panorama width it resolves, "
                "and the field of view that would resolve the recommended one")
      ->check(CLI::Range(16, 65536));
  p->add_option("--overlap", o.overlap,
                "field shared by neighbouring shots, [0, 0.9] (0.25; a JOB's capture.overlap)")
      ->check(CLI::Range(0.0, 0.9));
  p->add_option("--margin-deg", o.margin_deg,
                "calibration margin around the sampled directions, deg (0.5)")
      ->check(CLI::Range(0.0, 30.0));
  p->add_option("--mask-width", o.mask_width, "mask cells around the equator (1440: 0.25 deg)")
      ->check(CLI::Range(64, 8192));
  p->add_option("--rig", o.rig,
                "rig config (YAML): the capture-time model (axis speeds, settle time) and the "
                "lens (its camera's field of view and pixels); a JOB's capture.rig by default");
  p->add_option("--scene-depth-m", o.scene_depth_m,
                "distance of the nearest scene object, metres: estimate the parallax the "
                "image-based approximation makes there (render/validity.h)")
      ->check(CLI::PositiveNumber);
  p->add_option("--centre-offset-mm", o.centre_offset_mm,
                "with --scene-depth-m: the capture's optical centre from the head's rotation "
                "centre, mm (what calibration left)")
      ->check(CLI::NonNegativeNumber);
  p->add_option("--unit-m", o.unit_m,
                "with --scene-depth-m: the metric's unit of length (M, or the warp's R units) "
                "in metres; without it the curved region's parallax is not estimated")
      ->check(CLI::NonNegativeNumber);
  p->add_option("--max-parallax-px", o.max_parallax_px,
                "with --scene-depth-m: warn above this parallax, output pixels (1)")
      ->check(CLI::PositiveNumber);
  p->add_flag("--json", o.json, "machine-readable output");
  p->add_option("--mask-png", o.mask_png, "write the mask as a PNG (white: needed)");
  p->add_option("--plan-json", o.plan_json, "write the capture plan (with its mask) as JSON");
  return p;
}

namespace {

/// Whether the capture lens resolves the recommended panorama width `w`, and what would.
std::string lensAdvice(int w, double hfov_deg, int width_px) {
  const int lens = rig::lensPanoramaWidth(hfov_deg, width_px);
  if (lens >= w) {
    return fmt::format(
        "{:.0f} deg over {} px resolves {} px around, {:.1f}x what the frames need: stitching at "
        "{} keeps every detail they show ({:.0f}% fewer pixels)",
        hfov_deg, width_px, lens, double(lens) / w, w,
        100.0 * (1.0 - (double(w) * w) / (double(lens) * lens)));
  }
  return fmt::format(
      "{:.0f} deg over {} px resolves {} px around, {:.2f}x less than the frames need: a lens of "
      "at most {:.1f} deg across (the same sensor) would resolve it; with this one the "
      "panorama, not the render, limits the detail where the map magnifies most",
      hfov_deg, width_px, lens, double(w) / lens, rig::hfovForPanoramaWidth(w, width_px));
}

}  // namespace

int runPlan(const PlanOptions& o, std::ostream& out, std::ostream& err) {
  auto usage = [&](const Error& e) {
    fmt::print(err, "relcam plan: {}\n", e.describe());
    return 2;
  };
  Expected<std::vector<render::FrameRenderer::Frame>> frames =
      std::vector<render::FrameRenderer::Frame>{};
  std::vector<double> stops_mm;  // the job's dolly stops: the plan is shot at each
  std::filesystem::path rig_path = o.rig;
  double overlap = o.overlap;
  if (!o.job.empty()) {
    // The job's own frames, with its keyframes; its paths confined as `relcam run` does.
    daemon::Roots roots;
    roots.inputs = {std::filesystem::absolute(o.job).parent_path(), dataDirs().data,
                    dataDirs().config};
    auto resolved = roots.resolved();
    if (!resolved) return usage(resolved.error());
    auto job = daemon::loadJob(o.job, *resolved, daemon::JobLimits{});
    if (!job) return usage(job.error());
    if (!o.filter.empty()) {
      return usage(Error{ErrorCode::kInvalidArgument,
                         "--filter: a job's frames carry their own (render.filter)"});
    }
    if (job->capture) {
      // The capture the job would shoot: its rig (unless --rig) and overlap.
      stops_mm = job->capture->stops_mm;
      if (rig_path.empty()) rig_path = job->capture->rig;
      overlap = job->capture->overlap;
    }
    for (int k = 0; k < job->frames; ++k) {
      auto f = job->frameAt(k);
      if (!f) return usage(f.error());
      frames->push_back(std::move(*f));
    }
  } else {
    auto base = viewFrame(o);
    if (!base) return usage(base.error());
    auto filter = render::parseFilter(o.filter.empty() ? "bilinear" : o.filter);
    if (!filter) return usage(filter.error());
    base->settings.filter = *filter;
    std::optional<render::Keyframes> keys;
    if (!o.keyframe.empty()) {
      auto k = render::parseKeyframes(o.keyframe);
      if (!k) return usage(k.error());
      keys = std::move(*k);
    }
    frames = render::sequenceFrames(*base, keys ? &*keys : nullptr, o.frames);
    if (!frames) return usage(frames.error());
  }
  rig::CaptureTimeModel tm;
  std::string model = "default";
  double lens_hfov = 60.0, lens_vfov = 45.0;
  int lens_width = 0, lens_height = 0;  // pixels; 0: unknown
  if (!rig_path.empty()) {
    auto rc = rig::loadRigConfig(rig_path);
    if (!rc) return usage(rc.error());
    if (rc->mount.pan.max_speed > 0) tm.pan_deg_per_s = rc->mount.pan.max_speed;
    if (rc->mount.tilt.max_speed > 0) tm.tilt_deg_per_s = rc->mount.tilt.max_speed;
    if (rc->mount.dolly && rc->mount.dolly->max_speed > 0) {
      tm.dolly_mm_per_s = rc->mount.dolly->max_speed;
    }
    tm.settle_s = std::chrono::duration<double>(rc->mount.settle).count();
    model = rig_path.string();
    lens_hfov = rc->camera.hfov_deg;
    lens_width = rc->camera.width;
    lens_height = rc->camera.height;
  }
  if (o.lens_hfov_deg > 0) lens_hfov = o.lens_hfov_deg;
  // The rig camera's aspect for its own or an overridden horizontal field.
  if (lens_height > 0) lens_vfov = rig::verticalFov(lens_hfov, lens_width, lens_height);
  if (o.lens_vfov_deg > 0) lens_vfov = o.lens_vfov_deg;
  if (o.lens_width_px > 0) lens_width = o.lens_width_px;

  render::VisibilityOptions vo;
  vo.calibration_margin_deg = o.margin_deg;
  vo.mask_width = o.mask_width % 2 == 0 ? o.mask_width : o.mask_width + 1;
  auto vis = render::computeVisibility(*frames, vo);
  if (!vis) {
    fmt::print(err, "relcam plan: {}\n", vis.error().describe());
    return 1;
  }
  rig::PlanRequest rq;
  rq.hfov_deg = lens_hfov;
  rq.vfov_deg = lens_vfov;
  rq.overlap = overlap;
  rq.dolly_stops_mm = stops_mm;
  auto full = rig::CapturePlan::make(rq);
  if (!full) return usage(full.error());
  rq.mask = vis->mask;
  auto plan = rig::CapturePlan::make(rq);
  if (!plan) return usage(plan.error());
  const double t_plan = rig::estimateCaptureSeconds(*plan, tm);
  const double t_full = rig::estimateCaptureSeconds(*full, tm);
  const std::size_t n = plan->shots().size(), nf = full->shots().size();
  const double saving = nf > 0 ? 1.0 - double(n) / double(nf) : 0.0;

  if (!o.mask_png.empty()) {
    if (auto ok = writeMaskPng(o.mask_png, vis->mask); !ok) {
      fmt::print(err, "relcam plan: {}\n", ok.error().describe());
      return 1;
    }
  }
  if (!o.plan_json.empty()) {
    if (auto ok = writeFileAtomic(o.plan_json, plan->toJson().dump() + "\n"); !ok) {
      fmt::print(err, "relcam plan: {}\n", ok.error().describe());
      return 1;
    }
  }
  std::optional<render::ParallaxEstimate> parallax;
  if (o.scene_depth_m > 0) {
    render::ParallaxInputs in;
    in.scene_depth_m = o.scene_depth_m;
    in.centre_offset_mm = o.centre_offset_mm;
    in.unit_m = o.unit_m;
    in.max_parallax_px = o.max_parallax_px;
    auto e = render::estimateParallax(*frames, in);
    if (!e) return usage(e.error());
    parallax = *e;
  }
  const int w = vis->recommended_width;
  if (o.json) {
    nlohmann::json j = vis->summaryJson();
    j["shots"] = n;
    j["full_sphere_shots"] = nf;
    j["dolly_stops"] = std::max<std::size_t>(1, stops_mm.size());
    j["saving"] = saving;
    j["capture_s"] = t_plan;
    j["full_sphere_capture_s"] = t_full;
    j["time_model"] = {{"source", model},
                       {"pan_deg_per_s", tm.pan_deg_per_s},
                       {"tilt_deg_per_s", tm.tilt_deg_per_s},
                       {"settle_s", tm.settle_s},
                       {"shot_s", tm.shot_s}};
    j["lens"] = {{"hfov_deg", lens_hfov}, {"vfov_deg", lens_vfov}, {"overlap", overlap}};
    j["panorama"] = {{"width", w}, {"height", w / 2}};
    if (lens_width > 0) {
      j["lens"]["width_px"] = lens_width;
      j["panorama"]["lens_width"] = rig::lensPanoramaWidth(lens_hfov, lens_width);
      j["panorama"]["hfov_deg_for_width"] = rig::hfovForPanoramaWidth(w, lens_width);
      j["panorama"]["advice"] = lensAdvice(w, lens_hfov, lens_width);
    }
    if (parallax) j["parallax"] = parallax->toJson();
    out << j.dump(2) << "\n";
    return 0;
  }
  const YawPitch at = yawPitchFromDirection(vis->max_magnification_source);
  fmt::print(out, "frames:    {} ({} rays, {} escaped, {:.0f} ms)\n", vis->frames, vis->samples,
             vis->escaped, vis->ms);
  fmt::print(out, "coverage:  {:.1f}% of the sphere{}\n", 100.0 * vis->coverage,
             vis->full_sphere ? " (rays wind around the hole: every direction is seen)" : "");
  fmt::print(out, "shots:     {} of {} for the full sphere (saves {}, {:.0f}%){}\n", n, nf, nf - n,
             100.0 * saving,
             stops_mm.size() > 1 ? fmt::format(" over {} dolly stops", stops_mm.size()) : "");
  fmt::print(out,
             "capture:   {:.1f} s (full sphere {:.1f} s; model {}: pan {} deg/s, tilt {} deg/s, "
             "settle {} s, {} s a shot)\n",
             t_plan, t_full, model, tm.pan_deg_per_s, tm.tilt_deg_per_s, tm.settle_s, tm.shot_s);
  fmt::print(
      out,
      "panorama:  {} x {} recommended{}{} (magnification {:.1f} px/rad over 95% of the frames' "
      "area, largest {:.1f} at yaw {:.1f}, pitch {:.1f} deg; {:g} texels a pixel's "
      "footprint for the filter)\n",
      w, w / 2, vis->width_clamped ? " (clamped)" : "",
      vis->width_from_partial_scan ? " (from the part scanned before the whole sphere was needed)"
                                   : "",
      vis->sizing_magnification, vis->max_magnification, radToDeg(at.yaw), radToDeg(at.pitch),
      vis->texels_per_footprint);
  if (lens_width > 0) {
    fmt::print(out, "lens:      {}\n", lensAdvice(w, lens_hfov, lens_width));
  }
  if (parallax) {
    fmt::print(out, "parallax:  {:.3g} px in all, {} the {} px budget\n", parallax->totalPx(),
               parallax->exceeds() ? "over" : "within", o.max_parallax_px);
    for (const auto& line : parallax->describe()) fmt::print(out, "           {}\n", line);
  }
  return 0;
}

}  // namespace relcam::cli::detail
