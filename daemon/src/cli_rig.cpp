// `relcam rig status|move|park` and `relcam capture`: the rig from the command line.
//
// Wiring (daemon/src/cli.cpp): declare
//   namespace relcam::cli {
//   std::function<std::optional<int>()> addRigCommands(CLI::App& app, std::ostream& out,
//                                                      std::ostream& err);
//   }
// call `auto run_rig = addRigCommands(app, out, err);` before app.parse(), and after it
// `if (auto rc = run_rig()) return *rc;`. Link relcam_cli with relcam::rig.
// Exit codes as runCli: 0 success, 1 device or I/O failure, 2 bad usage or bad input.
//
// The simulated rig runs on virtual time (a ManualClock), so a simulated capture takes as long
// as its rendering and writing, and the summary reports the simulated rig's time per shot; a
// real rig runs on the system clock.

#include "cli_rig.h"

#include <fmt/format.h>
#include <fmt/ostream.h>

#include <CLI/CLI.hpp>
#include <charconv>
#include <functional>
#include <memory>
#include <optional>
#include <ostream>
#include <string>

#include "relcam/render/panorama.h"
#include "relcam/rig/capture_session.h"
#include "relcam/rig/rig_config.h"

namespace relcam::cli {

namespace {

struct RigCliOptions {
  std::string rig_file = "config/rig-sim.yaml";
  // rig move
  double pan_deg = 0, tilt_deg = 0, dolly_mm = 0;
  CLI::Option* o_dolly = nullptr;
  // capture
  std::string plan = "full";
  double overlap = 0.25;
  int stops = 1;
  std::string dolly_range;
  std::string out_dir;
  std::string scene;  ///< simulated camera: the far environment, a panorama file
  bool no_resume = false;
  int max_attempts = 3;
  double device_wait_s = 0.0;
  CLI::App* status = nullptr;
  CLI::App* move = nullptr;
  CLI::App* park = nullptr;
  CLI::App* capture = nullptr;
};

std::string describePose(const rig::MountPose& p) {
  std::string s = fmt::format("pan {:.3f} deg, tilt {:.3f} deg", p.pan_deg, p.tilt_deg);
  if (p.dolly_mm) s += fmt::format(", dolly {:.1f} mm", *p.dolly_mm);
  return s;
}

/// The clock for a rig: virtual time for the simulator, real time for hardware.
std::unique_ptr<rig::Clock> clockFor(const rig::RigConfig& c) {
  if (c.mount_driver == "sim") {
    return std::make_unique<rig::ManualClock>(std::chrono::system_clock::now());
  }
  return std::make_unique<rig::SystemClock>();
}

int exitCode(const Error& e) {
  return (e.code == ErrorCode::kParse || e.code == ErrorCode::kInvalidArgument) ? 2 : 1;
}

int runRig(const RigCliOptions& o, std::ostream& out, std::ostream& err) {
  auto cfg = rig::loadRigConfig(o.rig_file);
  if (!cfg) {
    fmt::print(err, "relcam rig: {}\n", cfg.error().describe());
    return 2;
  }
  auto clock = clockFor(*cfg);
  auto r = rig::makeRig(*cfg, *clock);
  if (!r) {
    fmt::print(err, "relcam rig: {}\n", r.error().describe());
    return exitCode(r.error());
  }
  rig::Mount& m = *r->mount;
  if (o.status->parsed()) {
    auto s = m.status();
    if (!s) {
      fmt::print(err, "relcam rig status: {}\n", s.error().describe());
      return 1;
    }
    if (s->position_known) {
      fmt::print(out, "rig {} (mount driver {}): connected, {}\n", cfg->name, m.driver(),
                 describePose(s->position));
    } else {
      fmt::print(out,
                 "rig {} (mount driver {}): connected, no position yet (no target since the "
                 "controller powered up; move, home or park first)\n",
                 cfg->name, m.driver());
    }
    fmt::print(out, "latched errors: {}\n", s->latched_errors.empty() ? "none" : s->latched_errors);
    return 0;
  }
  Expected<rig::MountPose> p;
  if (o.move->parsed()) {
    rig::MountPose target{o.pan_deg, o.tilt_deg, std::nullopt};
    if (*o.o_dolly) target.dolly_mm = o.dolly_mm;
    p = m.moveTo(target);
  } else {
    p = m.park();
  }
  if (!p) {
    fmt::print(err, "relcam rig: {}\n", p.error().describe());
    return exitCode(p.error());
  }
  fmt::print(out, "at {}\n", describePose(*p));
  return 0;
}

Expected<rig::PlanRequest> planRequest(const RigCliOptions& o, const rig::CameraInfo& cam) {
  rig::PlanRequest rq;
  rq.hfov_deg = cam.hfov_deg;
  rq.vfov_deg = cam.vfov_deg;
  rq.overlap = o.overlap;
  if (o.plan.rfind("region:", 0) == 0) {
    auto g = rig::parseRegion(std::string_view(o.plan).substr(7));
    if (!g) return std::unexpected(g.error());
    rq.region = *g;
  } else if (o.plan != "full") {
    return fail(
        ErrorCode::kInvalidArgument,
        fmt::format("--plan '{}': full or region:YAW_MIN:YAW_MAX:PITCH_MIN:PITCH_MAX", o.plan));
  }
  if (!o.dolly_range.empty() || o.stops != 1) {
    double a = 0, b = 0;
    const auto colon = o.dolly_range.find(':');
    const std::string_view ra = std::string_view(o.dolly_range).substr(0, colon);
    const std::string_view rb = colon == std::string::npos
                                    ? std::string_view()
                                    : std::string_view(o.dolly_range).substr(colon + 1);
    const auto pa = std::from_chars(ra.data(), ra.data() + ra.size(), a);
    const auto pb = std::from_chars(rb.data(), rb.data() + rb.size(), b);
    if (colon == std::string::npos || pa.ec != std::errc() || pb.ec != std::errc() ||
        pa.ptr != ra.data() + ra.size() || pb.ptr != rb.data() + rb.size()) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("--dolly-mm '{}': expected A:B in millimetres", o.dolly_range));
    }
    auto stops = rig::dollyStops(o.stops, a, b);
    if (!stops) return std::unexpected(stops.error());
    rq.dolly_stops_mm = *stops;
  }
  return rq;
}

int runCapture(const RigCliOptions& o, std::ostream& out, std::ostream& err) {
  auto cfg = rig::loadRigConfig(o.rig_file);
  if (!cfg) {
    fmt::print(err, "relcam capture: {}\n", cfg.error().describe());
    return 2;
  }
  rig::Environment environment;
  if (!o.scene.empty()) {
    if (cfg->camera_driver != "sim") {
      fmt::print(err, "relcam capture: --scene needs the simulated camera (camera.driver: sim)\n");
      return 2;
    }
    auto env = render::panoramaEnvironment(o.scene);
    if (!env) {
      fmt::print(err, "relcam capture: --scene: {}\n", env.error().describe());
      return 2;
    }
    environment = std::move(*env);
  }
  auto clock = clockFor(*cfg);
  auto r = rig::makeRig(*cfg, *clock, environment);
  if (!r) {
    fmt::print(err, "relcam capture: {}\n", r.error().describe());
    return exitCode(r.error());
  }
  auto rq = planRequest(o, r->camera->info());
  if (!rq) {
    fmt::print(err, "relcam capture: {}\n", rq.error().describe());
    return 2;
  }
  auto plan = rig::CapturePlan::make(*rq);
  if (!plan) {
    fmt::print(err, "relcam capture: {}\n", plan.error().describe());
    return 2;
  }
  rig::CaptureOptions co;
  co.out_dir = o.out_dir;
  co.resume = !o.no_resume;
  co.max_attempts = o.max_attempts;
  co.device_wait = std::chrono::duration_cast<rig::Clock::Duration>(
      std::chrono::duration<double>(o.device_wait_s));
  co.approach_deg = cfg->approach_deg;
  co.rig_json = cfg->toJson();
  if (!o.scene.empty()) co.rig_json["scene_panorama"] = o.scene;
  co.truth = r->truth();
  co.progress = [&err](const rig::CaptureProgress& p) {
    using E = rig::CaptureProgress::Event;
    switch (p.event) {
      case E::kWritten:
        fmt::print(err, "shot {} written ({}/{})\n", p.shot, p.done, p.total);
        break;
      case E::kRetry:
        fmt::print(err, "retrying shot {} (attempt {} failed): {}\n", p.shot, p.attempt, p.message);
        break;
      case E::kParked:
        if (!p.message.empty()) fmt::print(err, "parking failed: {}\n", p.message);
        break;
      case E::kWaiting:
        fmt::print(err, "shot {}: waiting for the device to come back (head parked): {}\n", p.shot,
                   p.message);
        break;
      case E::kDeviceBack:
        fmt::print(err, "shot {}: the device is back {}\n", p.shot, p.message);
        break;
      default: break;
    }
  };
  rig::CaptureSession session(*r->mount, *r->camera, *clock, *plan, co);
  auto s = session.run();
  if (!s) {
    fmt::print(err, "relcam capture: {}\n", s.error().describe());
    fmt::print(err,
               "the capture set in {} keeps every shot taken; run the same command to "
               "resume\n",
               o.out_dir);
    return exitCode(s.error());
  }
  // The simulated scene camera: ground truth for calibration tests, next to capture.json.
  if (auto g = r->writeGroundTruth(o.out_dir); !g) {
    fmt::print(err, "relcam capture: ground truth: {}\n", g.error().describe());
    return 1;
  }
  if (r->scene) fmt::print(out, "ground truth: {}/{}\n", o.out_dir, rig::kGroundTruthJson);
  const double n = static_cast<double>(std::max<std::size_t>(1, s->total));
  auto ms = [n](auto d) { return std::chrono::duration<double, std::milli>(d).count() / n; };
  fmt::print(out,
             "capture set {}: {} shots ({} taken now, {} already there, {} retries, {} device "
             "faults waited out)\n"
             "per shot: rig move+settle {:.0f} ms, capture {:.0f} ms; host render {:.1f} ms, "
             "write {:.1f} ms\n",
             o.out_dir, s->total, s->captured, s->skipped, s->retries, s->device_waits,
             ms(s->budget.move), ms(s->budget.capture), ms(s->budget.host_capture),
             ms(s->budget.host_write));
  return 0;
}

}  // namespace

std::function<std::optional<int>()> addRigCommands(CLI::App& app, std::ostream& out,
                                                   std::ostream& err) {
  auto o = std::make_shared<RigCliOptions>();
  CLI::App* rig_cmd = app.add_subcommand("rig", "The pan/tilt head: status, move, park.");
  rig_cmd->require_subcommand(1);
  o->status = rig_cmd->add_subcommand("status", "Connect and print the position and error flags.");
  o->move = rig_cmd->add_subcommand("move", "Move to --pan/--tilt degrees (and --dolly mm).");
  o->park = rig_cmd->add_subcommand("park", "Move to the configured park position.");
  for (CLI::App* sub : {o->status, o->move, o->park}) {
    sub->add_option("--rig", o->rig_file, "rig config YAML (default config/rig-sim.yaml)");
  }
  o->move->add_option("--pan", o->pan_deg, "pan (yaw) in degrees, positive turning right")
      ->required();
  o->move->add_option("--tilt", o->tilt_deg, "tilt (pitch) in degrees, positive up")->required();
  o->o_dolly = o->move->add_option("--dolly", o->dolly_mm, "dolly position, millimetres");

  o->capture =
      app.add_subcommand("capture",
                         "Capture a full or partial sphere (per dolly stop) into a capture set "
                         "(docs/capture-set.md); an interrupted capture resumes when run again.");
  o->capture->add_option("--rig", o->rig_file, "rig config YAML (default config/rig-sim.yaml)");
  o->capture->add_option("--plan", o->plan,
                         "full | region:YAW_MIN:YAW_MAX:PITCH_MIN:PITCH_MAX (degrees)");
  o->capture->add_option("--overlap", o->overlap, "overlap of neighbouring frames (default 0.25)")
      ->check(CLI::Range(0.0, 0.9));
  o->capture->add_option("--stops", o->stops, "dolly stops (default 1)")
      ->check(CLI::Range(1, 10000));
  o->capture->add_option("--dolly-mm", o->dolly_range, "dolly range A:B in millimetres");
  o->capture->add_option("--out", o->out_dir, "capture-set directory")->required();
  o->capture->add_option("--scene", o->scene,
                         "simulated camera only: the far environment it photographs, a panorama "
                         "file (default: the procedural sky and ground)");
  o->capture->add_flag("--no-resume", o->no_resume, "fail if --out already holds a capture set");
  o->capture->add_option("--max-attempts", o->max_attempts, "attempts per shot (default 3)")
      ->check(CLI::Range(1, 100));
  o->capture
      ->add_option("--device-wait", o->device_wait_s,
                   "seconds to wait, head parked, for a device that a fault took away "
                   "(unplugged) before giving up (default 0: give up once the attempts "
                   "are spent)")
      ->check(CLI::Range(0.0, 86400.0));

  return [o, &out, &err]() -> std::optional<int> {
    if (o->status->parsed() || o->move->parsed() || o->park->parsed()) return runRig(*o, out, err);
    if (o->capture->parsed()) return runCapture(*o, out, err);
    return std::nullopt;
  };
}

}  // namespace relcam::cli
