#include "relcam/render/pipeline.h"

#include <fmt/format.h>
#include <xxhash.h>

#include <charconv>
#include <chrono>
#include <optional>

#include "relcam/common/sphere.h"
#include "relcam/spectral/spectral.h"

namespace relcam::render {

using Clock = std::chrono::steady_clock;
static double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

Rgba PanoramaSource::sample(const Vec3& d) const {
  if (exact) return directionColour(d);
  if (is_grid) return gridColour(d, grid);
  if (faces) return sampleCube(*faces, d);
  return sampleEquirect(equirect, d);
}

int PanoramaSource::faceSize() const {
  if (faces) return (*faces)[0].width;
  if (exact || is_grid) return equirect.empty() ? 1024 : cubeFaceSizeFor(equirect.width);
  return cubeFaceSizeFor(equirect.width);
}

CubeFaces PanoramaSource::cube(int face_size) const {
  if (exact) return cubeFromFunction(face_size, directionColour);
  if (is_grid) {
    return cubeFromFunction(face_size, [this](const Vec3& d) { return gridColour(d, grid); });
  }
  if (faces) {
    if (face_size == (*faces)[0].width) return *faces;
    return cubeFromFunction(face_size, [this](const Vec3& d) { return sampleCube(*faces, d); });
  }
  return cubeFromEquirect(equirect, face_size);
}

Expected<PanoramaSource> loadPanoramaSource(const std::string& spec) {
  PanoramaSource p;
  p.spec = spec;
  if (spec == "directions") {
    p.exact = true;
    return p;
  }
  if (spec == "grid" || spec.starts_with("grid:")) {
    int width = 4096;
    if (spec.size() > 5) {
      const char* b = spec.data() + 5;
      auto [ptr, ec] = std::from_chars(b, spec.data() + spec.size(), width);
      if (ec != std::errc() || ptr != spec.data() + spec.size() || width < 64 || width > 32768) {
        return fail(ErrorCode::kInvalidArgument,
                    fmt::format("panorama '{}': grid:WIDTH needs WIDTH in 64..32768", spec));
      }
    }
    p.is_grid = true;
    p.equirect = Image(width, width / 2);  // size only: content is evaluated per direction
    return p;
  }
  auto img = loadImage(spec);
  if (!img) return std::unexpected(img.error());
  auto layout = panoramaLayoutOf(img->width, img->height);
  if (!layout) return fail(ErrorCode::kInvalidArgument, spec + ": " + layout.error().message);
  p.layout = *layout;
  if (p.layout == PanoramaLayout::kEquirect) {
    p.equirect = std::move(*img);
  } else {
    p.faces = std::make_shared<const CubeFaces>(cubeFromLayout(*img, p.layout));
  }
  return p;
}

double cameraBudgetRad(const OutputCamera& camera, double budget_px) {
  const double fov = camera.projection == Projection::kEquirect ? 360.0 : camera.fov_deg;
  return physics::pixelBudgetToRadians(budget_px, fov, camera.width);
}

Expected<PolarMap> makeReferenceMap(const physics::MetricParams& params, physics::MapMethod method,
                                    double budget_rad) {
  const bool closed = params.kind != physics::MetricKind::kAlcubierre;
  if (closed &&
      (method == physics::MapMethod::kAuto || method == physics::MapMethod::kClosedForm)) {
    auto map = physics::makeAberrationMap(params, physics::MapMethod::kClosedForm);
    if (!map) return std::unexpected(map.error());
    std::shared_ptr<physics::AberrationMap> shared(std::move(*map));
    return PolarMap([shared](double th) { return shared->eval(th); });
  }
  physics::LutBuildOptions bo;
  bo.budget_rad = std::max(budget_rad / 100.0, 1e-9);
  auto map = physics::makeAberrationMap(params, method, physics::toleranceForBudget(bo.budget_rad));
  if (!map) return std::unexpected(map.error());
  auto table = physics::AberrationTable::build(**map, bo);
  if (!table) return std::unexpected(table.error());
  auto shared = std::make_shared<physics::AberrationTable>(std::move(*table));
  return PolarMap([shared](double th) { return shared->eval(th); });
}

FrameRenderer::~FrameRenderer() {
  if (context_) (void)context_->makeCurrent();
  gl_.reset();
}

Expected<std::unique_ptr<FrameRenderer>> FrameRenderer::create(PanoramaSource panorama,
                                                               const Options& options) {
  std::unique_ptr<FrameRenderer> r(new FrameRenderer(std::move(panorama), options));
  if (options.backend == Backend::kGl) {
    GlContextOptions co;
    co.rasterizer_threads = options.rasterizer_threads;
    co.egl_device = options.egl_device;
    auto ctx = createGlContext(options.gl_platform, co, &r->platform_);
    if (!ctx) return std::unexpected(ctx.error());
    r->context_ = std::move(*ctx);
    auto gl = GlRenderer::create();
    if (!gl) return std::unexpected(gl.error());
    r->gl_ = std::move(*gl);
    const PanoramaSource& p = r->panorama_;
    if (auto ok = r->gl_->setPanorama(p.cube(p.faceSize()), p.exact); !ok) {
      return std::unexpected(ok.error());
    }
  }
  return r;
}

std::string FrameRenderer::describeBackend() const {
  if (options_.backend == Backend::kCpu) {
    return fmt::format("cpu reference ({0}x{0} samples per pixel)", options_.reference_samples);
  }
  return context_ ? "opengl " + context_->describe() : "opengl";
}

Expected<Image> FrameRenderer::render(const Frame& f, FrameReport* report) {
  const auto t0 = Clock::now();
  FrameReport rep;
  rep.backend = describeBackend();
  const double budget = cameraBudgetRad(f.settings.camera, f.budget_px);
  if (auto ok = f.settings.camera.validate(); !ok) return std::unexpected(ok.error());
  if (auto ok = f.view.metric.validate(); !ok) return std::unexpected(ok.error());
  Image out;
  if (options_.backend == Backend::kCpu) {
    auto map = makeReferenceMap(f.view.metric, f.method, budget);
    if (!map) return std::unexpected(map.error());
    ExactView view(f.view, std::move(*map));
    ReferenceSettings rs;
    rs.samples_per_axis = options_.reference_samples;
    rs.no_source = f.settings.no_source;
    rs.threads = options_.cpu_threads;
    if (f.settings.doppler) {
      static const auto table = spectral::ShiftTable::build();
      if (!table) return fail(ErrorCode::kNumerical, "colour shift table: " + table.error());
      spectral::Options so;
      so.searchlight = f.settings.searchlight;
      const spectral::ShiftTable* t = &*table;
      rs.shift = [t, so](const Rgba& c, double ratio) {
        const Eigen::Vector3f rgb = t->evaluate(c.head<3>(), ratio, so);
        return Rgba(rgb.x(), rgb.y(), rgb.z(), c.w());
      };
    }
    const PanoramaSource& p = panorama_;
    const auto t1 = Clock::now();
    out = renderReference(
        f.settings.camera, view, [&p](const Vec3& d) { return p.sample(d); }, rs);
    rep.timing.draw_ms = msSince(t1);
  } else {
    const std::string key = fmt::format("{}|{}|{:.6g}", f.view.metric.describe(),
                                        physics::mapMethodName(f.method), budget);
    if (key != cached_key_) {
      std::optional<GpuTable> planned;
      if (sweep_) planned = sweep_->at(f.view.metric, f.method, budget, &cached_report_);
      if (planned) {
        cached_table_ = std::move(*planned);
      } else {
        auto table = makeGpuTable(f.view.metric, f.method, budget, options_.table_cache_dir,
                                  &cached_report_);
        if (!table) return std::unexpected(table.error());
        cached_table_ = std::move(*table);
      }
      cached_key_ = key;
    }
    rep.table = cached_report_;
    if (auto ok = context_->makeCurrent(); !ok) return std::unexpected(ok.error());
    if (auto ok = gl_->setView(cached_table_, f.view); !ok) return std::unexpected(ok.error());
    auto img = gl_->render(f.settings, &rep.timing);
    if (!img) return std::unexpected(img.error());
    out = std::move(*img);
  }
  rep.total_ms = msSince(t0);
  if (report) *report = rep;
  return out;
}

Expected<SweepReport> FrameRenderer::planTables(const std::vector<Frame>& frames,
                                                const std::function<void(int, int)>& progress) {
  sweep_.reset();
  cached_key_.clear();
  SweepReport none;
  if (options_.backend == Backend::kCpu) {
    none.choice = "per-frame";
    none.reason = "the CPU reference builds its maps per frame";
    return none;
  }
  TableSweep::Options o;
  o.cache_dir = options_.table_cache_dir;
  o.progress = progress;
  auto planned = planSequenceTables(sequenceTableKeys(frames), o);
  if (!planned) return std::unexpected(planned.error());
  sweep_ = std::move(planned->sweep);
  return planned->report;
}

std::vector<SequenceFrameKey> sequenceTableKeys(const std::vector<FrameRenderer::Frame>& frames) {
  std::vector<SequenceFrameKey> keys;
  keys.reserve(frames.size());
  for (const FrameRenderer::Frame& f : frames) {
    keys.push_back({f.view.metric, f.method, cameraBudgetRad(f.settings.camera, f.budget_px)});
  }
  return keys;
}

Metadata frameMetadata(const FrameRenderer::Frame& f, const FrameRenderer::FrameReport& rep,
                       const std::string& panorama) {
  const auto& c = f.settings.camera;
  return {
      {"metric", f.view.metric.describe()},
      {"axis_deg", fmt::format("{},{}", radToDeg(f.view.axis_yaw), radToDeg(f.view.axis_pitch))},
      {"boost", f.view.boost ? fmt::format("{}", f.view.boost->beta) : "none"},
      {"camera",
       fmt::format("{} {}x{} fov {} deg look {},{},{} deg", projectionName(c.projection), c.width,
                   c.height, c.fov_deg, radToDeg(c.yaw), radToDeg(c.pitch), radToDeg(c.roll))},
      {"filter", filterName(f.settings.filter)},
      {"budget_px", fmt::format("{}", f.budget_px)},
      {"map_method", rep.table.method},
      {"table_hash", rep.table.param_hash.empty() ? "none" : rep.table.param_hash},
      {"backend", rep.backend},
      {"panorama", panorama}};
}

}  // namespace relcam::render
