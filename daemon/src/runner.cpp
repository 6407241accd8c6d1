#include "relcam/daemon/runner.h"

#include <fmt/format.h>
#include <sys/stat.h>
#include <xxhash.h>

#include <chrono>
#include <ctime>
#include <fstream>
#include <optional>
#include <vector>

#include "relcam/calib/calibration_file.h"
#include "relcam/common/atomic_file.h"
#include "relcam/common/sphere.h"
#include "relcam/render/movie.h"
#include "relcam/render/validity.h"
#include "relcam/rig/kinematics.h"
#include "stages.h"

namespace relcam::daemon {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

/// "YYYY:MM:DD HH:MM:SS" (EXIF style, as OpenEXR's DateTime) of a file's modification time.
std::string fileDateTime(const std::optional<fs::path>& p) {
  std::time_t t = 0;
  struct stat st {};
  if (p && ::stat(p->c_str(), &st) == 0) t = st.st_mtime;
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y:%m:%d %H:%M:%S", &tm);
  return buf;
}

/// A frame's place on a dolly path: the stop whose panorama it renders.
struct FrameStop {
  std::size_t stop = 0;
  double dolly_mm = 0.0;  ///< the stop's position
  double path_mm = 0.0;   ///< the frame's own position on the path (dolly_keys)
};

render::Metadata frameMetadata(const Job& job, const render::FrameRenderer::Frame& f,
                               const render::FrameRenderer::FrameReport& rep, int k,
                               const std::string& date_time, const std::optional<FrameStop>& at) {
  // The date is the panorama's (when the scene was captured), not the time of rendering: a
  // re-render writes the same bytes.
  render::Metadata m = {
      {"DateTime", date_time}, {"job", job.name}, {"frame", fmt::format("{}/{}", k, job.frames)}};
  if (at) {
    m.push_back({"relcam:stop", fmt::format("{}", at->stop)});
    m.push_back({"relcam:stop_dolly_mm", fmt::format("{}", at->dolly_mm)});
    m.push_back({"relcam:path_dolly_mm", fmt::format("{}", at->path_mm)});
  }
  for (auto& kv : render::frameMetadata(f, rep, job.panorama)) m.push_back(std::move(kv));
  return m;
}

}  // namespace

Expected<std::string> fileHash(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) return fail(ErrorCode::kIo, fmt::format("cannot read {}", p.string()), errno);
  XXH3_state_t* st = XXH3_createState();
  XXH3_64bits_reset(st);
  std::vector<char> buf(1 << 20);
  while (in) {
    in.read(buf.data(), std::streamsize(buf.size()));
    XXH3_64bits_update(st, buf.data(), std::size_t(in.gcount()));
  }
  const auto h = XXH3_64bits_digest(st);
  XXH3_freeState(st);
  return fmt::format("{:016x}", h);
}

void removeStaleTemporaries(const fs::path& dir) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string f = e.path().filename().string();
    if (f.starts_with(".") && f.find(".tmp-") != std::string::npos) fs::remove(e.path(), ec);
  }
}

std::string frameFileName(int k, std::string_view ext) {
  return fmt::format("frame_{:05d}.{}", k, ext);
}

namespace {

/// The renderer for a job: its panorama (content hash `pano_hash`) and backend.
Expected<render::FrameRenderer*> openRenderer(const Job& job, const std::string& pano_hash,
                                              const RunOptions& o, RendererCache& local) {
  render::FrameRenderer::Options ro;
  ro.backend = job.backend;
  ro.rasterizer_threads = o.threads;
  ro.cpu_threads = o.threads;
  ro.reference_samples = job.reference_samples;
  ro.table_cache_dir = o.table_cache;
  RendererCache& cache = o.renderers ? *o.renderers : local;
  return cache.get(job, job.panorama + "|" + pano_hash, ro);
}

/// Renders and writes one frame's outputs (each atomically), counting tables and time.
class FrameWriter {
 public:
  /// `date_time`: the frames' DateTime (EXIF style); empty: the panorama file's mtime.
  FrameWriter(const Job& job, render::FrameRenderer& r, fs::path out, std::string date_time = {})
      : job_(job),
        renderer_(r),
        out_(std::move(out)),
        png_{job.outputs.exposure, job.outputs.tone_map},
        date_time_(date_time.empty() ? fileDateTime(job.panorama_path) : std::move(date_time)) {}

  /// `at`: the dolly stop the frame renders from (jobs with several stops).
  Expected<void> write(int k, const std::optional<FrameStop>& at = std::nullopt) {
    auto f = job_.frameAt(k);
    if (!f) return std::unexpected(f.error());
    render::FrameRenderer::FrameReport rep;
    const auto t0 = Clock::now();
    auto img = renderer_.render(*f, &rep);
    if (!img) {
      return fail(img.error().code, fmt::format("frame {}: {}", k, img.error().message),
                  img.error().sys_errno);
    }
    render_ms_ += msSince(t0);
    const std::string table_key = rep.table.param_hash + rep.table.method;
    if (!rep.table.param_hash.empty() && table_key != last_table_) {
      if (rep.table.interpolated) {
        ++tables_interpolated_;
      } else if (!rep.table.planned) {  // a plan's tables are counted by the plan
        (rep.table.cached ? tables_loaded_ : tables_built_) += 1;
        table_ms_ += rep.table.table_ms + rep.table.resample_ms;
      }
      last_table_ = table_key;
    }
    const auto meta = frameMetadata(job_, *f, rep, k, date_time_, at);
    for (const char* ext : {"exr", "png"}) {
      if (!(std::string_view(ext) == "exr" ? job_.outputs.exr : job_.outputs.png)) continue;
      if (auto ok = render::writeImage(out_ / frameFileName(k, ext), *img, meta, png_); !ok) {
        return std::unexpected(ok.error());
      }
    }
    return {};
  }
  template <typename Result>
  void addTo(Result& r) const {
    r.render_ms += render_ms_;
    r.table_ms += table_ms_;
    r.tables_built += tables_built_;
    r.tables_loaded += tables_loaded_;
    r.tables_interpolated += tables_interpolated_;
  }

 private:
  const Job& job_;
  render::FrameRenderer& renderer_;
  fs::path out_;
  render::PngOptions png_;
  std::string date_time_;
  std::string last_table_;
  double render_ms_ = 0.0, table_ms_ = 0.0;
  int tables_built_ = 0, tables_loaded_ = 0, tables_interpolated_ = 0;
};

/// Plans the job's tables (planJobTables) and adds the plan's cost to the result.
template <typename Result>
Expected<std::shared_ptr<const render::TableSweep>> planTablesInto(const Job& job,
                                                                   const RunOptions& o,
                                                                   Result& res) {
  auto plan = planJobTables(job, o.table_cache);
  if (!plan) return std::unexpected(plan.error());
  const render::SweepReport& r = plan->report;
  res.tables = tablePlanJson(r);
  if (plan->sweep) {
    res.table_ms += r.build_ms;
    res.tables_built += r.built - r.loaded;
    res.tables_loaded += r.loaded;
  }
  if (o.log && r.choice != "single") o.log("tables: " + r.describe());
  return plan->sweep;
}

}  // namespace

Expected<render::FrameRenderer*> RendererCache::get(const Job& job, const std::string& key,
                                                    const render::FrameRenderer::Options& o) {
  const std::string full = fmt::format(
      "{}|{}|{}|{}|{}|{}|{}|{}", key, int(o.backend), o.rasterizer_threads, o.cpu_threads,
      o.reference_samples, o.table_cache_dir.string(), int(o.gl_platform), o.egl_device);
  if (renderer_ && full == key_) {
    ++hits_;
    return renderer_.get();
  }
  renderer_.reset();
  auto pano =
      render::loadPanoramaSource(job.panorama_path ? job.panorama_path->string() : job.panorama);
  if (!pano) return std::unexpected(pano.error());
  auto r = render::FrameRenderer::create(std::move(*pano), o);
  if (!r) return std::unexpected(r.error());
  renderer_ = std::move(*r);
  key_ = full;
  return renderer_.get();
}

Expected<render::SequenceTables> planJobTables(const Job& job, const fs::path& table_cache) {
  if (job.backend != render::Backend::kGl) {
    render::SequenceTables none;
    none.report.choice = "per-frame";
    none.report.reason = "the CPU reference builds its maps per frame";
    return none;
  }
  std::vector<render::FrameRenderer::Frame> frames;
  frames.reserve(std::size_t(std::max(job.frames, 0)));
  for (int k = 0; k < job.frames; ++k) {
    auto f = job.frameAt(k);
    if (!f) return std::unexpected(f.error());
    frames.push_back(std::move(*f));
  }
  render::TableSweep::Options so;
  so.cache_dir = table_cache;
  return render::planSequenceTables(render::sequenceTableKeys(frames), so);
}

nlohmann::json tablePlanJson(const render::SweepReport& r) {
  nlohmann::json j = {{"choice", r.choice}, {"distinct", r.distinct}, {"summary", r.describe()}};
  if (!r.parameter.empty()) j["parameter"] = r.parameter;
  if (r.choice == "interpolated" || (r.choice == "per-frame" && r.built > 0)) {
    j["range"] = {r.lo, r.hi};
    j["built"] = r.built;
    j["loaded"] = r.loaded;
    j["interpolated"] = r.interpolated;
    j["checks"] = r.checks;
    j["build_ms"] = r.build_ms;
    j["per_frame_estimate_ms"] = r.per_frame_estimate_ms;
    j["budget_rad"] = r.budget_rad;
    j["worst_check_rad"] = r.worst_check_rad;
  }
  if (!r.reason.empty()) j["reason"] = r.reason;
  return j;
}

nlohmann::json RunResult::toJson() const {
  nlohmann::json j = {{"completed", completed},
                      {"frames_done", frames_done},
                      {"resumed_from", resumed_from},
                      {"tables_built", tables_built},
                      {"tables_loaded", tables_loaded},
                      {"tables_interpolated", tables_interpolated},
                      {"render_ms", render_ms},
                      {"table_ms", table_ms},
                      {"movie_ms", movie_ms},
                      {"total_ms", total_ms},
                      {"outputs", outputs}};
  if (!tables.is_null()) j["tables"] = tables;
  if (!stitch.is_null()) {
    j["capture"] = {{"shots", shots_total},
                    {"captured", shots_captured},
                    {"skipped", shots_skipped},
                    {"retries", shot_retries},
                    {"capture_ms", capture_ms}};
    j["stitch"] = stitch;
    j["stitch"]["stitched_now"] = stitched_now;
    j["stitch"]["from_cache"] = panorama_from_cache;
    j["stitch"]["stitch_ms"] = stitch_ms;
  }
  if (!validity.is_null()) j["validity"] = validity;
  return j;
}

namespace {

Expected<void> writeCheckpointFile(const fs::path& path, const std::string& job_hash,
                                   const std::string& pano_hash, int frames_done, int frames_total,
                                   bool movie) {
  nlohmann::json j = {{"schema", 1},
                      {"job_hash", job_hash},
                      {"panorama_hash", pano_hash},
                      {"frames_done", frames_done},
                      {"frames_total", frames_total},
                      {"movie_done", movie}};
  return writeFileAtomic(path, j.dump() + "\n");
}

}  // namespace

Expected<void> writeRunCheckpoint(const Job& job, const fs::path& dir, int frames_done,
                                  bool movie_done) {
  auto pano_hash = panoramaHash(job);
  if (!pano_hash) return std::unexpected(pano_hash.error());
  return writeCheckpointFile(dir / ".checkpoint.json", jobHash(job), *pano_hash, frames_done,
                             job.frames, movie_done);
}

Expected<std::string> panoramaHash(const Job& job) {
  if (!job.panorama_path) return job.panorama;
  return fileHash(*job.panorama_path);
}

bool frameOnDisk(const Job& job, const fs::path& dir, int k) {
  std::error_code ec;
  return (!job.outputs.png || fs::exists(dir / frameFileName(k, "png"), ec)) &&
         (!job.outputs.exr || fs::exists(dir / frameFileName(k, "exr"), ec));
}

nlohmann::json RangeResult::toJson() const {
  nlohmann::json j = {{"completed", completed},
                      {"rendered", rendered},
                      {"skipped", skipped},
                      {"tables_built", tables_built},
                      {"tables_loaded", tables_loaded},
                      {"tables_interpolated", tables_interpolated},
                      {"render_ms", render_ms},
                      {"table_ms", table_ms},
                      {"total_ms", total_ms}};
  if (!tables.is_null()) j["tables"] = tables;
  return j;
}

Expected<RangeResult> renderFrameRange(const Job& job, int begin, int end, const RunOptions& o,
                                       const std::function<void(int, bool)>& on_frame) {
  const auto t_start = Clock::now();
  if (begin < 0 || end > job.frames || begin > end) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("frame range [{}, {}) is not within the job's {} frames", begin, end,
                            job.frames));
  }
  std::error_code ec;
  fs::create_directories(o.out_dir, ec);
  if (ec) {
    return fail(ErrorCode::kIo,
                fmt::format("cannot create {}: {}", o.out_dir.string(), ec.message()), ec.value());
  }
  RangeResult res;
  std::optional<FrameWriter> writer;
  RendererCache local;
  std::shared_ptr<const render::TableSweep> plan;
  for (int k = begin; k < end; ++k) {
    if (o.should_stop && o.should_stop()) {
      res.total_ms = msSince(t_start);
      if (writer) writer->addTo(res);
      return res;
    }
    const bool on_disk = frameOnDisk(job, o.out_dir, k);
    if (on_disk) {
      ++res.skipped;
    } else {
      if (!writer) {  // the panorama and the context only when a frame is left to render
        auto hash = panoramaHash(job);
        if (!hash) return std::unexpected(hash.error());
        auto renderer = openRenderer(job, *hash, o, local);
        if (!renderer) return std::unexpected(renderer.error());
        auto planned = planTablesInto(job, o, res);
        if (!planned) return std::unexpected(planned.error());
        (*renderer)->setTablePlan(*planned);
        writer.emplace(job, **renderer, o.out_dir);
      }
      if (auto ok = writer->write(k); !ok) return std::unexpected(ok.error());
      ++res.rendered;
    }
    if (on_frame) on_frame(k, !on_disk);
  }
  if (writer) writer->addTo(res);
  res.completed = true;
  res.total_ms = msSince(t_start);
  return res;
}

namespace {

/// The calibrated optical centre's largest distance from the head's rotation centre over the
/// head's range (mm): what the blend, which warps every shot as if from the rotation centre,
/// leaves as parallax for a near object.
Expected<double> calibratedCentreOffsetMm(const fs::path& calibration) {
  auto cal = calib::readCalibration(calibration);
  if (!cal) return std::unexpected(cal.error());
  double m = 0.0;
  for (int pan = -180; pan < 180; pan += 30) {
    for (int tilt = -90; tilt <= 90; tilt += 15) {
      m = std::max(m, rig::cameraPose(cal->kinematics, double(pan), double(tilt)).centre_mm.norm());
    }
  }
  return m;
}

/// The validity check of the image-based approximation (render/validity.h) for the job's
/// frames: null when there is no scene depth. Up to 8 frames, evenly over the sequence.
Expected<nlohmann::json> checkValidity(const Job& job, const nlohmann::json& stitch,
                                       const std::function<void(std::string_view)>& log) {
  const ValidityCheck& v = job.validity;
  render::ParallaxInputs in;
  in.unit_m = v.unit_m;
  in.max_parallax_px = v.max_parallax_px;
  const double stitched_depth = stitch.is_object() ? stitch.value("nearest_feature_m", 0.0) : 0.0;
  in.scene_depth_m = v.scene_depth_m ? *v.scene_depth_m : stitched_depth;
  if (!(in.scene_depth_m > 0)) {
    if (!v.given) return nlohmann::json();
    // Asked for, but the stitch summary has no depth (every track at infinity, or a summary
    // written before stitches recorded it).
    const std::string msg =
        "validity: no scene depth to check against (the stitch found no near feature); give "
        "validity.scene_depth_m";
    if (v.strict) return fail(ErrorCode::kInvalidArgument, msg + " (validity.strict)");
    log(msg);
    return nlohmann::json{{"checked", false}, {"warnings", {msg}}};
  }
  const std::string depth_from = v.scene_depth_m ? "the job" : "the stitch's nearest feature";
  std::string offset_from = "the job";
  if (v.centre_offset_mm) {
    in.centre_offset_mm = *v.centre_offset_mm;
  } else if (job.stitch) {
    auto c = calibratedCentreOffsetMm(job.stitch->calibration);
    if (!c) return std::unexpected(c.error());
    in.centre_offset_mm = *c;
    offset_from = "the calibration";
  } else {
    offset_from = "none given";
  }
  const auto t0 = Clock::now();
  const int n = std::min(job.frames, 8);
  std::vector<render::FrameRenderer::Frame> frames;
  for (int i = 0; i < n; ++i) {
    const int k = n > 1 ? int(std::lround(double(i) * (job.frames - 1) / (n - 1))) : 0;
    auto f = job.frameAt(k);
    if (!f) return std::unexpected(f.error());
    // An estimate: a coarse table by the cheapest method does (the job's own budget and
    // integrator are for its frames: a geodesic-* method would trace every sample).
    f->budget_px = std::max(f->budget_px, 0.5);
    f->method = physics::MapMethod::kAuto;
    frames.push_back(std::move(*f));
  }
  auto e = render::estimateParallax(frames, in);
  if (!e) return std::unexpected(e.error());
  nlohmann::json j = e->toJson();
  j["scene_depth_from"] = depth_from;
  j["centre_offset_from"] = offset_from;
  j["frames_checked"] = n;
  j["ms"] = msSince(t0);
  const auto lines = e->describe();
  if (e->exceeds()) {
    nlohmann::json w = nlohmann::json::array();
    const std::string head = fmt::format(
        "validity: the image-based approximation is off by up to {:.3g} px, over "
        "the {:.3g} px budget (scene depth {:.3g} m from {}; checked in {:.0f} ms)",
        e->totalPx(), in.max_parallax_px, in.scene_depth_m, depth_from, msSince(t0));
    if (v.strict) {
      std::string msg = head;
      for (const auto& l : lines) msg += "; " + l;
      return fail(ErrorCode::kInvalidArgument, msg + " (validity.strict: the job is refused)");
    }
    log(head);
    w.push_back(head);
    for (const auto& l : lines) {
      log(fmt::format("validity:   {}", l));
      w.push_back(l);
    }
    j["warnings"] = w;
  } else {
    log(
        fmt::format("validity: within the {:.3g} px budget ({:.3g} px; scene depth {:.3g} m from "
                    "{}; checked in {:.0f} ms)",
                    in.max_parallax_px, e->totalPx(), in.scene_depth_m, depth_from, msSince(t0)));
  }
  return j;
}

}  // namespace

Expected<RunResult> runJob(const Job& job_in, const RunOptions& o) {
  const auto t_start = Clock::now();
  RunResult res;
  auto log = [&](std::string_view msg) {
    if (o.log) o.log(msg);
  };
  // A job whose panorama comes from the rig spends part of its progress in capture and stitch.
  const bool staged = job_in.stitch.has_value();
  const double w_capture = staged && job_in.capture ? 0.35 : 0.0, w_stitch = staged ? 0.15 : 0.0;
  const double w_render = 1.0 - w_capture - w_stitch;
  auto report = [&](std::string stage, int done, double fraction) {
    if (o.progress) {
      o.progress(Progress{std::move(stage), done, job_in.frames,
                          w_capture + w_stitch + w_render * fraction});
    }
  };
  std::error_code ec;
  fs::create_directories(o.out_dir, ec);
  if (ec) {
    return fail(ErrorCode::kIo,
                fmt::format("cannot create {}: {}", o.out_dir.string(), ec.message()), ec.value());
  }
  removeStaleTemporaries(o.out_dir);

  // A job that states its scene depth needs nothing from the stitch to be checked: a strict
  // one is refused before the rig moves.
  if (job_in.validity.given && job_in.validity.scene_depth_m) {
    auto v = checkValidity(job_in, nlohmann::json(), log);
    if (!v) return std::unexpected(v.error());
    res.validity = std::move(*v);
  }

  // Capture and stitch: the job as rendered reads the stitched panorama (one per dolly stop).
  Job staged_job;
  std::string date_time;
  std::vector<detail::StopPanorama> stops;
  if (staged) {
    auto st = detail::preparePanorama(job_in, o,
                                      [&](const std::string& stage, int done, int total, double f) {
                                        if (!o.progress) return;
                                        // "waiting": the capture, parked for a device.
                                        const bool cap = stage == "capture" || stage == "waiting";
                                        const double base = cap ? 0.0 : w_capture;
                                        const double w = cap ? w_capture : w_stitch;
                                        o.progress(Progress{stage, done, total, base + w * f});
                                      });
    if (!st) return std::unexpected(st.error());
    res.stitch = st->stitch.is_null() ? nlohmann::json::object() : st->stitch;
    res.shots_total = st->shots_total;
    res.shots_captured = st->shots_captured;
    res.shots_skipped = st->shots_skipped;
    res.shot_retries = st->retries;
    res.capture_ms = st->capture_ms;
    res.stitch_ms = st->stitch_ms;
    res.stitched_now = st->stitched_now;
    res.panorama_from_cache = st->from_cache;
    if (!st->completed) {
      res.total_ms = msSince(t_start);
      log("stopped before the render (the capture set is kept)");
      return res;
    }
    staged_job = job_in;
    staged_job.panorama_path = st->path;
    date_time = st->date_time;
    stops = st->stops;
  }
  const Job& job = staged ? staged_job : job_in;
  // A path of panoramas: frame k renders from the stop nearest its dolly position.
  const bool several = stops.size() > 1;
  std::vector<double> stops_mm;
  std::vector<Job> stop_jobs;  // the job as rendered from each stop's panorama
  for (const auto& sp : stops) {
    stops_mm.push_back(sp.dolly_mm.value_or(0.0));
    stop_jobs.push_back(job);
    stop_jobs.back().panorama_path = o.out_dir / sp.panorama;
  }
  auto frameStop = [&](int k) -> std::optional<FrameStop> {
    if (!several) return std::nullopt;
    const std::size_t i = job.stopAt(k, stops_mm);
    return FrameStop{stops[i].stop, stops_mm[i], job.dollyAt(k, stops_mm)};
  };

  // Near objects against the image-based approximation: a warning in the result, or (strict)
  // the job refused before any frame.
  // (A job that states its scene depth was checked before its capture.) Without a validity
  // section the check is advice: its own failure is a warning, not the job's.
  if (!(job.validity.given && job.validity.scene_depth_m) && (job.validity.given || staged)) {
    auto v = checkValidity(job, res.stitch, log);
    if (!v && job.validity.given) return std::unexpected(v.error());
    if (!v) {
      log(fmt::format("validity: warning: not checked: {}", v.error().describe()));
    } else {
      res.validity = std::move(*v);
    }
  }

  // The checkpoint: resume only a run of this very job on this very panorama (every stop's).
  report("load", 0, 0.0);
  std::string pano_hash;
  for (const Job& sj : several ? stop_jobs : std::vector<Job>{job}) {
    auto h = panoramaHash(sj);
    if (!h) return std::unexpected(h.error());
    pano_hash += (pano_hash.empty() ? "" : ",") + *h;
  }
  const std::string job_hash = jobHash(job);
  const fs::path checkpoint = o.out_dir / ".checkpoint.json";
  int start = 0;
  bool movie_done = false;
  if (auto text = readFile(checkpoint, 1u << 16)) {
    auto j = nlohmann::json::parse(*text, nullptr, false);
    if (!j.is_discarded() && j.value("job_hash", "") == job_hash &&
        j.value("panorama_hash", "") == pano_hash) {
      start = std::clamp(j.value("frames_done", 0), 0, job.frames);
      movie_done = j.value("movie_done", false);
    } else {
      log("checkpoint belongs to another job or panorama: starting over");
    }
  }
  // Every frame before the checkpoint must still be there.
  for (int k = 0; k < start; ++k) {
    if (!frameOnDisk(job, o.out_dir, k)) {
      log(fmt::format("frame {} is missing: resuming there", k));
      start = k;
      movie_done = false;
      break;
    }
  }
  auto writeCheckpoint = [&](int frames_done, bool movie) {
    return writeCheckpointFile(checkpoint, job_hash, pano_hash, frames_done, job.frames, movie);
  };
  res.resumed_from = start;
  if (start > 0) log(fmt::format("resuming at frame {} of {}", start, job.frames));

  const int total_steps = job.frames + (job.outputs.movie ? std::max(1, job.frames / 10) : 0);
  if (start < job.frames) {
    RendererCache local;
    std::optional<FrameWriter> writer;
    std::optional<std::size_t> writer_stop;  // the stop `writer` renders from
    auto plan = planTablesInto(job, o, res);
    if (!plan) return std::unexpected(plan.error());
    for (int k = start; k < job.frames; ++k) {
      if (o.should_stop && o.should_stop()) {
        res.frames_done = k;
        res.total_ms = msSince(t_start);
        if (writer) writer->addTo(res);
        log(fmt::format("stopped after frame {} (checkpoint kept)", k));
        return res;
      }
      const auto at = frameStop(k);
      const std::size_t i = several ? job.stopAt(k, stops_mm) : 0;
      if (!writer || writer_stop != i) {
        // The first frame, or the path reaches the next stop: its panorama.
        if (writer) writer->addTo(res);
        writer.reset();
        const Job& sj = several ? stop_jobs[i] : job;
        auto h = panoramaHash(sj);
        if (!h) return std::unexpected(h.error());
        auto renderer = openRenderer(sj, *h, o, local);
        if (!renderer) return std::unexpected(renderer.error());
        (*renderer)->setTablePlan(*plan);
        writer.emplace(sj, **renderer, o.out_dir, date_time);
        writer_stop = i;
        if (several) {
          log(fmt::format("frames from stop {} (dolly {} mm): {}", at->stop, at->dolly_mm,
                          stops[i].panorama));
        }
      }
      if (auto ok = writer->write(k, at); !ok) return std::unexpected(ok.error());
      if (auto ok = writeCheckpoint(k + 1, false); !ok) return std::unexpected(ok.error());
      report("frames", k + 1, double(k + 1) / total_steps);
    }
    if (writer) writer->addTo(res);
  }
  res.frames_done = job.frames;
  if (job.outputs.movie && !(movie_done && fs::exists(o.out_dir / "movie.mp4", ec))) {
    if (o.should_stop && o.should_stop()) {
      res.total_ms = msSince(t_start);
      return res;
    }
    report("movie", job.frames, double(job.frames) / total_steps);
    const auto t0 = Clock::now();
    if (auto ok =
            render::encodeMovie(o.out_dir / "frame_%05d.png", job.fps, o.out_dir / "movie.mp4");
        !ok) {
      return std::unexpected(ok.error());
    }
    res.movie_ms = msSince(t0);
    if (auto ok = writeCheckpoint(job.frames, true); !ok) return std::unexpected(ok.error());
  }
  for (int k = 0; k < job.frames; ++k) {
    if (job.outputs.png) res.outputs.push_back(frameFileName(k, "png"));
    if (job.outputs.exr) res.outputs.push_back(frameFileName(k, "exr"));
  }
  if (job.outputs.movie) res.outputs.push_back("movie.mp4");
  for (const auto& sp : stops) {
    res.outputs.push_back(sp.panorama);
    res.outputs.push_back(sp.report);
  }
  if (several && res.stitch.contains("stops")) {
    // Which frames each stop's panorama rendered.
    for (std::size_t i = 0; i < stops.size(); ++i) {
      int n = 0;
      for (int k = 0; k < job.frames; ++k) n += job.stopAt(k, stops_mm) == i ? 1 : 0;
      res.stitch["stops"][i]["frames"] = n;
    }
  }
  res.completed = true;
  res.total_ms = msSince(t_start);
  report("done", job.frames, 1.0);
  return res;
}

}  // namespace relcam::daemon
