#include "relcam/daemon/runner.h"

#include <fmt/format.h>
#include <sys/stat.h>
#include <xxhash.h>

#include <chrono>
#include <ctime>
#include <fstream>
#include <vector>

#include "relcam/common/atomic_file.h"
#include "relcam/common/sphere.h"
#include "relcam/render/movie.h"

namespace relcam::daemon {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

/// xxh3 of a file's content, streamed.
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

/// Removes temporaries left by a run that was killed mid-write (.NAME.tmp-*).
void removeStaleTemporaries(const fs::path& dir) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string f = e.path().filename().string();
    if (f.starts_with(".") && f.find(".tmp-") != std::string::npos) fs::remove(e.path(), ec);
  }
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

render::Metadata frameMetadata(const Job& job, const render::FrameRenderer::Frame& f,
                               const render::FrameRenderer::FrameReport& rep, int k) {
  // The date is the panorama's (when the scene was captured), not the time of rendering: a
  // re-render writes the same bytes.
  render::Metadata m = {{"DateTime", fileDateTime(job.panorama_path)},
                        {"job", job.name},
                        {"frame", fmt::format("{}/{}", k, job.frames)}};
  for (auto& kv : render::frameMetadata(f, rep, job.panorama)) m.push_back(std::move(kv));
  return m;
}

}  // namespace

std::string frameFileName(int k, std::string_view ext) {
  return fmt::format("frame_{:05d}.{}", k, ext);
}

Expected<render::FrameRenderer*> RendererCache::get(const Job& job, const std::string& key,
                                                    const render::FrameRenderer::Options& o) {
  const std::string full =
      fmt::format("{}|{}|{}|{}|{}|{}", key, int(o.backend), o.rasterizer_threads, o.cpu_threads,
                  o.reference_samples, o.table_cache_dir.string());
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

nlohmann::json RunResult::toJson() const {
  return {{"completed", completed},         {"frames_done", frames_done},
          {"resumed_from", resumed_from},   {"tables_built", tables_built},
          {"tables_loaded", tables_loaded}, {"render_ms", render_ms},
          {"table_ms", table_ms},           {"movie_ms", movie_ms},
          {"total_ms", total_ms},           {"outputs", outputs}};
}

Expected<RunResult> runJob(const Job& job, const RunOptions& o) {
  const auto t_start = Clock::now();
  RunResult res;
  auto log = [&](std::string_view msg) {
    if (o.log) o.log(msg);
  };
  auto report = [&](std::string stage, int done, double fraction) {
    if (o.progress) o.progress(Progress{std::move(stage), done, job.frames, fraction});
  };
  std::error_code ec;
  fs::create_directories(o.out_dir, ec);
  if (ec) {
    return fail(ErrorCode::kIo,
                fmt::format("cannot create {}: {}", o.out_dir.string(), ec.message()), ec.value());
  }
  removeStaleTemporaries(o.out_dir);

  // The checkpoint: resume only a run of this very job on this very panorama.
  report("load", 0, 0.0);
  std::string pano_hash = job.panorama;
  if (job.panorama_path) {
    auto h = fileHash(*job.panorama_path);
    if (!h) return std::unexpected(h.error());
    pano_hash = *h;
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
    const bool png_ok = !job.outputs.png || fs::exists(o.out_dir / frameFileName(k, "png"), ec);
    const bool exr_ok = !job.outputs.exr || fs::exists(o.out_dir / frameFileName(k, "exr"), ec);
    if (!png_ok || !exr_ok) {
      log(fmt::format("frame {} is missing: resuming there", k));
      start = k;
      movie_done = false;
      break;
    }
  }
  auto writeCheckpoint = [&](int frames_done, bool movie) -> Expected<void> {
    nlohmann::json j = {{"schema", 1},
                        {"job_hash", job_hash},
                        {"panorama_hash", pano_hash},
                        {"frames_done", frames_done},
                        {"frames_total", job.frames},
                        {"movie_done", movie}};
    return writeFileAtomic(checkpoint, j.dump() + "\n");
  };
  res.resumed_from = start;
  if (start > 0) log(fmt::format("resuming at frame {} of {}", start, job.frames));

  const int total_steps = job.frames + (job.outputs.movie ? std::max(1, job.frames / 10) : 0);
  if (start < job.frames) {
    render::FrameRenderer::Options ro;
    ro.backend = job.backend;
    ro.rasterizer_threads = o.threads;
    ro.cpu_threads = o.threads;
    ro.reference_samples = job.reference_samples;
    ro.table_cache_dir = o.table_cache;
    RendererCache local;
    RendererCache& cache = o.renderers ? *o.renderers : local;
    auto renderer = cache.get(job, job.panorama + "|" + pano_hash, ro);
    if (!renderer) return std::unexpected(renderer.error());
    const render::PngOptions png{job.outputs.exposure, job.outputs.tone_map};
    std::string last_table;
    for (int k = start; k < job.frames; ++k) {
      if (o.should_stop && o.should_stop()) {
        res.frames_done = k;
        res.total_ms = msSince(t_start);
        log(fmt::format("stopped after frame {} (checkpoint kept)", k));
        return res;
      }
      auto f = job.frameAt(k);
      if (!f) return std::unexpected(f.error());
      render::FrameRenderer::FrameReport rep;
      const auto t0 = Clock::now();
      auto img = (*renderer)->render(*f, &rep);
      if (!img) {
        return fail(img.error().code, fmt::format("frame {}: {}", k, img.error().message),
                    img.error().sys_errno);
      }
      res.render_ms += msSince(t0);
      const std::string table_key = rep.table.param_hash + rep.table.method;
      if (!rep.table.param_hash.empty() && table_key != last_table) {
        (rep.table.cached ? res.tables_loaded : res.tables_built) += 1;
        res.table_ms += rep.table.table_ms + rep.table.resample_ms;
        last_table = table_key;
      }
      const auto meta = frameMetadata(job, *f, rep, k);
      if (job.outputs.exr) {
        if (auto ok = render::writeImage(o.out_dir / frameFileName(k, "exr"), *img, meta, png);
            !ok) {
          return std::unexpected(ok.error());
        }
      }
      if (job.outputs.png) {
        if (auto ok = render::writeImage(o.out_dir / frameFileName(k, "png"), *img, meta, png);
            !ok) {
          return std::unexpected(ok.error());
        }
      }
      if (auto ok = writeCheckpoint(k + 1, false); !ok) return std::unexpected(ok.error());
      report("frames", k + 1, double(k + 1) / total_steps);
    }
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
  res.completed = true;
  res.total_ms = msSince(t_start);
  report("done", job.frames, 1.0);
  return res;
}

}  // namespace relcam::daemon
