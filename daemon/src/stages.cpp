#include "stages.h"

#include <fmt/format.h>
#include <xxhash.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <thread>

#include "relcam/calib/calibration_file.h"
#include "relcam/calib/stitch.h"
#include "relcam/common/atomic_file.h"
#include "relcam/daemon/cache.h"
#include "relcam/render/panorama.h"
#include "relcam/render/visibility.h"
#include "relcam/rig/capture_session.h"
#include "relcam/rig/capture_set.h"
#include "relcam/rig/rig_config.h"

namespace relcam::daemon::detail {

namespace fs = std::filesystem;
using SteadyClock = std::chrono::steady_clock;

namespace {

double msSince(SteadyClock::time_point t0) {
  return std::chrono::duration<double, std::milli>(SteadyClock::now() - t0).count();
}

/// "2027-01-15T08:00:00.000Z" -> "2027:01:15 08:00:00" (OpenEXR's DateTime, EXIF style).
std::string exifDateTime(const std::string& iso) {
  if (iso.size() < 19) return {};
  std::string d = iso.substr(0, 19);
  d[4] = d[7] = ':';
  d[10] = ' ';
  return d;
}

/// The job's frames, keyframes applied.
Expected<std::vector<render::FrameRenderer::Frame>> jobFrames(const Job& job) {
  std::vector<render::FrameRenderer::Frame> frames;
  for (int k = 0; k < job.frames; ++k) {
    auto f = job.frameAt(k);
    if (!f) return std::unexpected(f.error());
    frames.push_back(std::move(*f));
  }
  return frames;
}

/// The capture plan for the job: full sphere, a region, or only what the job's frames see.
/// A render plan also sizes the panorama: `recommended_width` gets the planner's width.
Expected<rig::CapturePlan> jobPlan(const Job& job, const rig::CameraInfo& cam,
                                   std::optional<int>& recommended_width) {
  const CaptureStage& c = *job.capture;
  rig::PlanRequest rq;
  rq.hfov_deg = cam.hfov_deg;
  rq.vfov_deg =
      cam.vfov_deg > 0 ? cam.vfov_deg : rig::verticalFov(cam.hfov_deg, cam.width, cam.height);
  rq.overlap = c.overlap;
  rq.dolly_stops_mm = c.stops_mm;
  if (c.plan.starts_with("region:")) {
    auto g = rig::parseRegion(std::string_view(c.plan).substr(7));
    if (!g) return std::unexpected(g.error());
    rq.region = *g;
  } else if (c.plan == "render") {
    auto frames = jobFrames(job);
    if (!frames) return std::unexpected(frames.error());
    auto vis = render::computeVisibility(*frames);
    if (!vis) return std::unexpected(vis.error());
    rq.mask = vis->mask;
    recommended_width = vis->recommended_width;
  }
  return rig::CapturePlan::make(rq);
}

/// Captures OUT/capture/ (resuming the set there). Sets `stopped` when should_stop ended it.
Expected<void> runCapture(const Job& job, const RunOptions& o, const fs::path& dir,
                          const StageReport& report, PanoramaStages& st, bool& stopped) {
  const CaptureStage& c = *job.capture;
  auto cfg = rig::loadRigConfig(c.rig);
  if (!cfg) return std::unexpected(cfg.error());
  rig::Environment environment;
  if (c.scene) {
    auto env = render::panoramaEnvironment(*c.scene);
    if (!env) return std::unexpected(env.error());
    environment = std::move(*env);
  }
  // The simulated rig runs on virtual time from ManualClock's fixed epoch, so a simulated job
  // writes the same bytes on every run (the frames' DateTime is the capture's start); a real rig
  // runs on the system clock.
  std::unique_ptr<rig::Clock> clock;
  if (cfg->mount_driver == "sim") {
    clock = std::make_unique<rig::ManualClock>();
  } else {
    clock = std::make_unique<rig::SystemClock>();
  }
  auto r = rig::makeRig(*cfg, *clock, environment);
  if (!r) return std::unexpected(r.error());
  auto plan = jobPlan(job, r->camera->info(), st.recommended_width);
  if (!plan) return std::unexpected(plan.error());
  if (c.plan == "render") {
    // Checked at parse time for the other plans.
    if (auto ok = plan->checkLimits(rig::MountLimits{
            cfg->mount.pan.limits, cfg->mount.tilt.limits,
            cfg->mount.dolly ? std::optional(cfg->mount.dolly->limits) : std::nullopt});
        !ok) {
      return std::unexpected(ok.error());
    }
    if (c.max_shots > 0 && plan->shots().size() > std::size_t(c.max_shots)) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("capture: the plan from the render has {} shots, more than the "
                              "limit of {}",
                              plan->shots().size(), c.max_shots));
    }
    if (o.log) {
      o.log(fmt::format(
          "capture: {} shots cover what the frames see (plan: render{})", plan->shots().size(),
          c.stops_mm.size() > 1
              ? fmt::format(", {} per dolly stop", plan->shots().size() / c.stops_mm.size())
              : ""));
    }
  }
  rig::CaptureOptions co;
  co.out_dir = dir;
  co.resume = true;
  co.max_attempts = c.max_attempts;
  co.device_wait = std::chrono::duration_cast<rig::Clock::Duration>(
      std::chrono::duration<double>(c.device_wait_s));
  co.approach_deg = cfg->approach_deg;
  co.rig_json = cfg->toJson();
  if (c.scene) co.rig_json["scene_panorama"] = c.scene->string();
  co.truth = r->truth();
  std::atomic<bool> stop_requested{false};
  rig::CaptureSession* session = nullptr;
  std::optional<std::string> last_park;  // the last park's error ("" when it parked)
  co.progress = [&](const rig::CaptureProgress& p) {
    using E = rig::CaptureProgress::Event;
    if (p.event == E::kParked) last_park = p.message;
    if (p.event == E::kWritten || p.event == E::kSkipped) {
      report("capture", int(p.done), int(p.total), p.total ? double(p.done) / double(p.total) : 1);
    } else if (p.event == E::kRetry && o.log) {
      o.log(fmt::format("capture: retrying shot {} (attempt {} failed): {}", p.shot, p.attempt,
                        p.message));
    } else if (p.event == E::kParked && !p.message.empty() && o.log) {
      o.log(fmt::format("capture: parking failed: {}", p.message));
    } else if (p.event == E::kWaiting) {
      report("waiting", int(p.done), int(p.total), p.total ? double(p.done) / double(p.total) : 1);
      if (o.log) {
        o.log(
            fmt::format("capture: shot {}: waiting up to {:.0f} s for the device to come back "
                        "(head parked): {}",
                        p.shot, c.device_wait_s, p.message));
      }
    } else if (p.event == E::kDeviceBack) {
      report("capture", int(p.done), int(p.total), p.total ? double(p.done) / double(p.total) : 1);
      if (o.log) o.log(fmt::format("capture: shot {}: the device is back {}", p.shot, p.message));
    }
    if (o.should_stop && o.should_stop() && !stop_requested.exchange(true) && session) {
      session->requestStop();
    }
  };
  // Also polled while the capture waits for a device, when no progress comes.
  co.should_stop = [&] {
    if (!(o.should_stop && o.should_stop())) return false;
    stop_requested.store(true);
    return true;
  };
  rig::CaptureSession s(*r->mount, *r->camera, *clock, *plan, co);
  session = &s;
  const auto t0 = SteadyClock::now();
  auto sum = s.run();
  st.capture_ms += msSince(t0);
  const auto& got = s.summary();
  st.shots_total = int(got.total);
  st.shots_captured = int(got.captured);
  st.shots_skipped = int(got.skipped);
  st.retries = int(got.retries);
  if (!sum) {
    if (stop_requested.load()) {
      stopped = true;
      if (o.log) {
        o.log(fmt::format("capture stopped after {} of {} shots (the set is kept; {})",
                          got.captured + got.skipped, got.total,
                          !last_park           ? "the head was not moved"
                          : last_park->empty() ? "the rig is parked"
                                               : "the head could not be parked"));
      }
      return {};
    }
    Error e = sum.error();
    // Say where the head is only when the last park said so: a mount that is gone cannot park.
    const std::string head = !last_park           ? ""
                             : last_park->empty() ? "; the rig is parked"
                                                  : "; the head could not be parked";
    e.message = fmt::format("capture: {} (the capture set in {} keeps every shot taken{})",
                            e.message, dir.string(), head);
    return std::unexpected(std::move(e));
  }
  if (auto g = r->writeGroundTruth(dir); !g) return std::unexpected(g.error());
  if (o.log) {
    o.log(
        fmt::format("capture: {} shots ({} now, {} already there, {} retries, {} device "
                    "fault{} waited out)",
                    got.total, got.captured, got.skipped, got.retries, got.device_waits,
                    got.device_waits == 1 ? "" : "s"));
  }
  return {};
}

/// An existing capture set named by a job is untrusted: its files must be regular files inside
/// it (a symlink could lead the stitcher out of the input roots).
Expected<void> checkCaptureSetFiles(const fs::path& dir, const rig::CaptureSet& set) {
  std::error_code ec;
  auto check = [&](const std::string& name) -> Expected<void> {
    const fs::path p = dir / name;
    const auto s = fs::symlink_status(p, ec);
    if (ec || !fs::is_regular_file(s)) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("capture set {}: {} is not a regular file (symlinks are refused)",
                              dir.string(), name));
    }
    return {};
  };
  if (auto ok = check(rig::kCaptureJson); !ok) return ok;
  for (const auto& shot : set.shots) {
    if (shot.file.find('/') != std::string::npos || shot.file.starts_with(".")) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("capture set {}: shot file '{}' is not a plain name", dir.string(),
                              shot.file));
    }
    if (auto ok = check(shot.file); !ok) return ok;
  }
  return {};
}

using Shots = std::vector<rig::ShotRecord>;

/// What a stitch depends on: the images (their SHA-256), the calibration and the options.
Expected<std::string> stitchKey(const Job& job, const Shots& shots) {
  auto cal = fileHash(job.stitch->calibration);
  if (!cal) return std::unexpected(cal.error());
  std::string s = fmt::format("stitch/1|{}|{}|{}", *cal, job.stitch->width, job.stitch->bands);
  for (const auto& shot : shots) s += fmt::format("|{}:{}", shot.index, shot.sha256);
  return fmt::format("{:016x}", XXH3_64bits(s.data(), s.size()));
}

/// The shared panorama cache's key: SHA-256 (jobs are untrusted: another job must not be able
/// to make a panorama that answers for this one) of the calibration's bytes, the stitch options
/// and every shot's SHA-256.
Expected<std::string> panoramaCacheKey(const Job& job, const Shots& shots) {
  auto cal = readFile(job.stitch->calibration, 64u << 20);
  if (!cal) return std::unexpected(cal.error());
  std::string s =
      fmt::format("relcam-panorama/1|{}|{}|{}",
                  rig::sha256Hex({reinterpret_cast<const std::uint8_t*>(cal->data()), cal->size()}),
                  job.stitch->width, job.stitch->bands);
  for (const auto& shot : shots) s += fmt::format("|{}:{}", shot.index, shot.sha256);
  return rig::sha256Hex({reinterpret_cast<const std::uint8_t*>(s.data()), s.size()});
}

constexpr std::size_t kMaxCachedPanoramaBytes = std::size_t(2) << 30;

std::string sha256Of(const std::string& bytes) {
  return rig::sha256Hex({reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size()});
}

/// A cached panorama for `key` into `dst` (atomically), with its stitch summary and report;
/// nullopt when there is none or it does not match its recorded SHA-256 (then it is stitched
/// and cached again). Only writing `dst` can fail the job.
Expected<std::optional<nlohmann::json>> panoramaFromCache(const fs::path& cache,
                                                          const std::string& key,
                                                          const fs::path& dst,
                                                          const RunOptions& o) {
  auto meta_text = readFile(cache / (key + ".json"), 16u << 20);
  if (!meta_text) return std::optional<nlohmann::json>{};
  auto meta = nlohmann::json::parse(*meta_text, nullptr, false);
  if (meta.is_discarded() || !meta.is_object() || meta.value("schema", 0) != 1) {
    return std::optional<nlohmann::json>{};
  }
  auto bytes = readFile(cache / (key + ".exr"), kMaxCachedPanoramaBytes);
  if (!bytes || sha256Of(*bytes) != meta.value("sha256", "")) {
    if (o.log)
      o.log(fmt::format("panorama cache: {}.exr is missing or damaged: stitching again", key));
    return std::optional<nlohmann::json>{};
  }
  if (auto ok = writeFileAtomic(dst, std::as_bytes(std::span(bytes->data(), bytes->size()))); !ok) {
    return std::unexpected(ok.error());
  }
  touchCacheFile(cache / (key + ".exr"));  // its last use, for relcamd's pruning (cache.h)
  touchCacheFile(cache / (key + ".json"));
  return std::optional<nlohmann::json>{std::move(meta)};
}

/// Stores a stitched panorama in the cache: the image first, then its record (a record names
/// only a whole image). A failure is a warning: the job has its panorama.
void panoramaToCache(const fs::path& cache, const std::string& key, const fs::path& src,
                     const nlohmann::json& summary, const nlohmann::json& report,
                     const RunOptions& o) {
  auto warn = [&](const Error& e) {
    if (o.log) o.log(fmt::format("panorama cache: warning: not stored: {}", e.describe()));
  };
  std::error_code ec;
  fs::create_directories(cache, ec);
  auto bytes = readFile(src, kMaxCachedPanoramaBytes);
  if (!bytes) return warn(bytes.error());
  if (auto ok = writeFileAtomic(cache / (key + ".exr"),
                                std::as_bytes(std::span(bytes->data(), bytes->size())));
      !ok) {
    return warn(ok.error());
  }
  const nlohmann::json meta = {
      {"schema", 1}, {"sha256", sha256Of(*bytes)}, {"summary", summary}, {"report", report}};
  if (auto ok = writeFileAtomic(cache / (key + ".json"), meta.dump() + "\n"); !ok) warn(ok.error());
}

nlohmann::json stitchSummary(const calib::StitchResult& r) {
  std::size_t by_features = 0;
  for (const auto& s : r.shots) by_features += s.from_features ? 1 : 0;
  return {{"shots", r.shots.size()},
          {"shots_placed_by_features", by_features},
          {"coverage_percent", 100.0 * r.coverage},
          {"residual_rms_px", r.rms_px},
          {"nearest_feature_m", r.nearest_feature_m},
          {"width", r.panorama.width},
          {"height", r.panorama.height},
          {"diagnostics", r.diagnostics}};
}

/// Stitches one stop's shots into OUT/<sp.panorama> with its report: skipped when the state
/// file records the same key, copied when the panorama cache has it. false: should_stop ended
/// it (resumable).
Expected<bool> stitchStop(const Job& job, const RunOptions& o, const fs::path& dir,
                          const Shots& shots, bool several, StopPanorama& sp,
                          const std::string& date_time, const std::string& state_name) {
  const fs::path path = o.out_dir / sp.panorama;
  const std::string where =
      several ? fmt::format(" (stop {}, dolly {} mm)", sp.stop, *sp.dolly_mm) : "";
  auto key = stitchKey(job, shots);
  if (!key) return std::unexpected(key.error());
  const fs::path state = o.out_dir / state_name;
  std::error_code ec;
  if (auto text = readFile(state, 1u << 20); text && fs::exists(path, ec)) {
    auto j = nlohmann::json::parse(*text, nullptr, false);
    if (!j.is_discarded() && j.value("key", "") == *key) {
      sp.stitch = j.value("summary", nlohmann::json::object());
      return true;
    }
  }
  auto saveState = [&]() -> Expected<void> {
    const nlohmann::json j = {{"schema", 1}, {"key", *key}, {"summary", sp.stitch}};
    return writeFileAtomic(state, j.dump() + "\n");
  };
  // Stitched before, by this or another job, from the same images, calibration and options.
  std::string cache_key;
  if (!o.panorama_cache.empty()) {
    auto ck = panoramaCacheKey(job, shots);
    if (!ck) return std::unexpected(ck.error());
    cache_key = *ck;
    auto cached = panoramaFromCache(o.panorama_cache, cache_key, path, o);
    if (!cached) return std::unexpected(cached.error());
    if (*cached) {
      sp.stitch = (**cached).value("summary", nlohmann::json::object());
      if (auto ok =
              writeFileAtomic(o.out_dir / sp.report,
                              (**cached).value("report", nlohmann::json::object()).dump(2) + "\n");
          !ok) {
        return std::unexpected(ok.error());
      }
      if (auto ok = saveState(); !ok) return std::unexpected(ok.error());
      if (o.log) {
        o.log(fmt::format("stitch{}: the panorama cache has it ({})", where,
                          cache_key.substr(0, 16)));
      }
      sp.from_cache = true;
      return true;
    }
  }
  if (o.should_stop && o.should_stop()) return false;
  auto cal = calib::readCalibration(job.stitch->calibration);
  if (!cal) return std::unexpected(cal.error());
  calib::StitchOptions so;
  so.width = job.stitch->width;  // settled: a width stitchWidth keeps
  so.max_width = std::max(so.max_width, job.stitch->width);
  so.bands = job.stitch->bands;
  so.threads = o.threads > 0 ? o.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  so.deterministic = true;
  if (several) so.stop = sp.stop;
  so.progress = [&](const std::string& m) {
    if (!o.log) return;
    // "stitch: 24 shots ..." -> "stitch (stop 1, dolly 200 mm): 24 shots ..."
    o.log(several && m.starts_with("stitch:") ? "stitch" + where + m.substr(6) : m);
  };
  so.should_stop = o.should_stop;  // SIGTERM need not wait for the whole stitch
  const auto t0 = SteadyClock::now();
  auto r = calib::stitchCapture(dir, *cal, so);
  if (!r && r.error().sys_errno == ECANCELED && o.should_stop && o.should_stop()) {
    if (o.log)
      o.log(fmt::format("{}{}; it runs again at the next start", r.error().message, where));
    return false;  // not completed: the job stops, resumable
  }
  if (!r) {
    Error e = r.error();
    e.message = fmt::format("stitch{}: {}", where, e.message);
    return std::unexpected(std::move(e));
  }
  for (const auto& d : r->diagnostics) {
    if (o.log) o.log(fmt::format("stitch{}: warning: {}", where, d));
  }
  // The report with its timings beside the panorama; the panorama's own metadata without them,
  // so that the same capture stitches to the same bytes.
  const nlohmann::json stitch_report = calib::stitchReport(*r);
  if (auto ok = writeFileAtomic(o.out_dir / sp.report, stitch_report.dump(2) + "\n"); !ok) {
    return std::unexpected(ok.error());
  }
  r->timings = {};
  if (auto ok = calib::writePanoramaExr(path, *r, date_time); !ok) {
    return std::unexpected(ok.error());
  }
  sp.stitch_ms = msSince(t0);
  sp.stitch = stitchSummary(*r);
  sp.stitched_now = true;
  if (!cache_key.empty()) {
    panoramaToCache(o.panorama_cache, cache_key, path, sp.stitch, stitch_report, o);
  }
  if (auto ok = saveState(); !ok) return std::unexpected(ok.error());
  return true;
}

/// The job's stitch with its width settled to a number (so that the stitch's keys name the
/// panorama it makes): `render` becomes the width the planner recommends for the frames
/// (render/visibility.h), or the lens' resolution where that is less; the lens' resolution
/// (`lens`, 0) its number. `choice` gets what was chosen and why (the result's
/// stitch.panorama_width).
Expected<StitchStage> settleStitchWidth(const Job& job, PanoramaStages& st, const RunOptions& o) {
  StitchStage s = *job.stitch;
  auto cal = calib::readCalibration(s.calibration);
  if (!cal) return std::unexpected(cal.error());
  // The widths as the stitch makes them (rounded for its pyramid), within the operator's limit;
  // the lens' resolution also within the stitcher's own default cap.
  auto made = [&](int width, int cap) {
    calib::StitchOptions so;
    so.width = width;
    so.bands = s.bands;
    so.max_width = cap;
    return calib::stitchWidth(*cal, so);
  };
  const int lens_cap = std::min(s.max_width, calib::StitchOptions{}.max_width);
  const int lens = made(0, lens_cap);
  nlohmann::json& j = st.width_choice;
  j = {{"lens_width", lens}};
  if (!s.width_from_render) {
    s.width = s.width == 0 ? lens : made(s.width, s.max_width);
    j["choice"] = job.stitch->width == 0 ? "lens" : "job";
    j["width"] = s.width;
    return s;
  }
  if (!st.recommended_width) {
    // Planned here, from the frames (a full or region capture, or an existing capture set), for
    // the width alone: on 1 deg cells, a sixteenth of the rays of the capture plan's 0.25 deg
    // (docs/jobs.md "Panorama width": the same widths on the example jobs).
    const auto t0 = SteadyClock::now();
    auto frames = jobFrames(job);
    if (!frames) return std::unexpected(frames.error());
    render::VisibilityOptions vo;
    vo.mask_width = 360;
    auto vis = render::computeVisibility(*frames, vo);
    if (!vis) return std::unexpected(vis.error());
    st.recommended_width = vis->recommended_width;
    j["plan_ms"] = msSince(t0);
  }
  const int rec = *st.recommended_width;
  j["recommended_width"] = rec;
  s.width = std::min(made(rec, s.max_width), lens);
  s.width_from_render = false;
  j["width"] = s.width;
  if (rec <= lens) {
    j["choice"] = "render";
    j["reason"] = fmt::format(
        "the frames need {} px around; the lens resolves {} ({:.0f}% fewer pixels than at the "
        "lens' resolution)",
        rec, lens, 100.0 * (1.0 - (double(s.width) * s.width) / (double(lens) * lens)));
  } else {
    j["choice"] = "lens";
    // A pinhole's field for the width; a fisheye's centre resolves what its f says alone.
    const std::string advice =
        cal->lens.model == lens::Lens::Model::kFisheye
            ? ""
            : fmt::format(
                  " (a lens of at most {:.1f} deg across, on the same sensor, would "
                  "resolve it)",
                  rig::hfovForPanoramaWidth(rec, cal->width));
    j["reason"] = fmt::format(
        "the frames need {} px around, {:.2f}x more than the lens resolves ({}{}): the panorama, "
        "not the render, limits the detail where the map magnifies most{}",
        rec, double(rec) / lens, lens, lens == lens_cap ? ", the most a stitch makes" : "", advice);
  }
  if (o.log) {
    o.log(fmt::format("stitch: panorama {} x {}: {}", s.width, s.width / 2,
                      j["reason"].get<std::string>()));
  }
  return s;
}

}  // namespace

Expected<PanoramaStages> preparePanorama(const Job& job_in, const RunOptions& o,
                                         const StageReport& report) {
  Job job = job_in;  // with its stitch width settled, below
  PanoramaStages st;
  st.path = o.out_dir / "panorama.exr";
  fs::path dir;
  if (job.capture) {
    dir = o.out_dir / "capture";
    bool stopped = false;
    if (auto ok = runCapture(job, o, dir, report, st, stopped); !ok) {
      return std::unexpected(ok.error());
    }
    if (stopped) return st;
  } else {
    dir = *job.capture_set;
  }
  auto set = rig::readCaptureSet(dir, /*verify_images=*/true);
  if (!set) return std::unexpected(set.error());
  if (!job.capture) {
    if (auto ok = checkCaptureSetFiles(dir, *set); !ok) return std::unexpected(ok.error());
  }
  st.date_time = exifDateTime(set->created);
  if (st.shots_total == 0) st.shots_total = int(set->shots.size());

  // One panorama per dolly stop, in stop order.
  std::map<std::size_t, Shots> by_stop;
  for (const auto& shot : set->shots) by_stop[shot.stop].push_back(shot);
  if (by_stop.empty()) {
    return fail(ErrorCode::kInvalidArgument, fmt::format("{}: no shots to stitch", dir.string()));
  }
  if (job.capture && !job.capture->stops_mm.empty() &&
      by_stop.size() != job.capture->stops_mm.size()) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("{}: {} of the job's {} dolly stops have shots", dir.string(),
                            by_stop.size(), job.capture->stops_mm.size()));
  }
  const bool several = by_stop.size() > 1;
  if (!several && !job.dolly_keys.empty() && !job.capture) {
    return fail(
        ErrorCode::kInvalidArgument,
        fmt::format("sequence.keyframes.dolly_mm: the capture set {} has one stop", dir.string()));
  }
  auto settled = settleStitchWidth(job, st, o);
  if (!settled) return std::unexpected(settled.error());
  job.stitch = *settled;
  std::size_t done = 0;
  for (const auto& [stop, shots] : by_stop) {
    StopPanorama sp;
    sp.stop = stop;
    sp.dolly_mm = shots.front().commanded.dolly_mm;
    if (several && !sp.dolly_mm) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("{}: stop {} has no dolly position", dir.string(), stop));
    }
    const std::string suffix = several ? fmt::format("-stop{}", stop) : "";
    sp.panorama = "panorama" + suffix + ".exr";
    sp.report = "stitch-report" + suffix + ".json";
    report("stitch", int(done), int(by_stop.size()), double(done) / double(by_stop.size()));
    auto ok =
        stitchStop(job, o, dir, shots, several, sp, st.date_time, ".stitch" + suffix + ".json");
    if (!ok) return std::unexpected(ok.error());
    if (!*ok) return st;  // stopped: resumable
    st.stitch_ms += sp.stitch_ms;
    st.stops.push_back(std::move(sp));
    ++done;
    report("stitch", int(done), int(by_stop.size()), double(done) / double(by_stop.size()));
  }
  st.path = o.out_dir / st.stops.front().panorama;
  st.stitched_now = std::any_of(st.stops.begin(), st.stops.end(),
                                [](const StopPanorama& p) { return p.stitched_now; });
  st.from_cache = std::all_of(st.stops.begin(), st.stops.end(),
                              [](const StopPanorama& p) { return p.from_cache; });
  if (!several) {
    st.stitch = st.stops.front().stitch;
  } else {
    nlohmann::json stops = nlohmann::json::array();
    double coverage = 100.0, rms = 0.0, nearest = 0.0;
    std::size_t shots = 0;
    for (const auto& p : st.stops) {
      nlohmann::json e = p.stitch;
      e["stop"] = p.stop;
      e["dolly_mm"] = *p.dolly_mm;
      e["panorama"] = p.panorama;
      coverage = std::min(coverage, p.stitch.value("coverage_percent", 0.0));
      rms = std::max(rms, p.stitch.value("residual_rms_px", 0.0));
      const double d = p.stitch.value("nearest_feature_m", 0.0);
      if (d > 0 && (nearest == 0 || d < nearest)) nearest = d;
      shots += p.stitch.value("shots", std::size_t(0));
      stops.push_back(std::move(e));
    }
    st.stitch = {{"shots", shots},
                 {"coverage_percent", coverage},
                 {"residual_rms_px", rms},
                 {"nearest_feature_m", nearest},
                 {"stops", std::move(stops)}};
  }
  st.stitch["panorama_width"] = st.width_choice;
  st.completed = true;
  return st;
}

}  // namespace relcam::daemon::detail
