#include "relcam/rig/rig_config.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <filesystem>
#include <limits>

#include "relcam/common/atomic_file.h"
#include "relcam/common/sphere.h"
#include "relcam/common/yaml.h"
#include "relcam/rig/libusb_transport.h"

namespace relcam::rig {

namespace {

using yaml::MapReader;
using yaml::Node;

#define RELCAM_TRY(var, expr)                                      \
  auto var##_result = (expr);                                      \
  if (!var##_result) return std::unexpected(var##_result.error()); \
  auto var = std::move(*var##_result)

Expected<void> checkRange(const Node& at, std::string_view key, double v, double lo, double hi) {
  if (v < lo || v > hi) {
    return std::unexpected(at.error(fmt::format("{} = {} is outside [{}, {}]", key, v, lo, hi)));
  }
  return {};
}

Expected<ServoAxisConfig> parseAxis(const Node& n, std::string_view name, int max_channel,
                                    ServoAxisConfig d) {
  RELCAM_TRY(m, MapReader::of(n, fmt::format("axis '{}'", name)));
  ServoAxisConfig a = d;
  RELCAM_TRY(ch, m.requiredInteger("channel", 0, max_channel));
  a.channel = static_cast<int>(ch);
  RELCAM_TRY(p0, m.optional<double>("pulse_at_zero_us", d.pulse_at_zero_us));
  RELCAM_TRY(k, m.required<double>("us_per_unit"));
  RELCAM_TRY(lo, m.required<double>("min"));
  RELCAM_TRY(hi, m.required<double>("max"));
  RELCAM_TRY(pmin, m.optional<double>("min_pulse_us", d.min_pulse_us));
  RELCAM_TRY(pmax, m.optional<double>("max_pulse_us", d.max_pulse_us));
  RELCAM_TRY(vs, m.optional<double>("max_speed", 0.0));
  RELCAM_TRY(va, m.optional<double>("max_accel", 0.0));
  RELCAM_TRY(park, m.optional<double>("park", 0.0));
  RELCAM_TRY(home, m.optional<double>("home", 0.0));
  if (auto f = m.finish(); !f) return std::unexpected(f.error());
  if (k == 0.0) return std::unexpected(n.find("us_per_unit")->error("us_per_unit must not be 0"));
  if (!(lo < hi)) return std::unexpected(n.find("min")->error("min must be less than max"));
  if (!(pmin < pmax) || pmin < 64 || pmax > 4000) {
    return std::unexpected(n.error("need 64 <= min_pulse_us < max_pulse_us <= 4000"));
  }
  if (vs < 0 || va < 0) return std::unexpected(n.error("max_speed and max_accel must be >= 0"));
  a.pulse_at_zero_us = p0;
  a.us_per_unit = k;
  a.limits = {lo, hi};
  a.min_pulse_us = pmin;
  a.max_pulse_us = pmax;
  a.max_speed = vs;
  a.max_accel = va;
  a.park = park;
  a.home = home;
  // Every reachable position, park and home must map into the servo's pulse range.
  const std::array<std::pair<std::string_view, double>, 4> checks{
      {{"min", lo}, {"max", hi}, {"park", park}, {"home", home}}};
  for (const auto& [what, v] : checks) {
    if (what == "park" || what == "home") {
      if (!a.limits.contains(v)) {
        return std::unexpected(
            n.error(fmt::format("{} = {} is outside min..max of axis '{}'", what, v, name)));
      }
    }
    if (auto q = a.toQus(v, name); !q) {
      return std::unexpected(n.error(fmt::format("{}: {}", what, q.error().message)));
    }
  }
  return a;
}

Expected<std::array<double, 3>> triple(const Node& n) {
  if (!n.isSequence() || n.children().size() != 3) {
    return std::unexpected(n.error("expected a list of 3 numbers"));
  }
  std::array<double, 3> a{};
  for (std::size_t i = 0; i < 3; ++i) {
    auto v = yaml::asDouble(n.children()[i]);
    if (!v) return std::unexpected(v.error());
    a[i] = *v;
  }
  return a;
}

/// mount.sim.faults / camera.sim.faults: a list of {at_move | at_capture, fault, for_s, count,
/// power_cycled}.
Expected<std::vector<SimFault>> parseFaults(const Node& n, bool camera) {
  const std::string what = camera ? "camera.sim.faults" : "mount.sim.faults";
  const std::string at_key = camera ? "at_capture" : "at_move";
  if (!n.isSequence()) return std::unexpected(n.error(what + ": expected a list of faults"));
  if (n.children().size() > 1000) return std::unexpected(n.error(what + ": at most 1000 faults"));
  std::vector<SimFault> out;
  for (const Node& fn : n.children()) {
    RELCAM_TRY(m, MapReader::of(fn, what + " entry"));
    SimFault f;
    RELCAM_TRY(at, m.requiredInteger(at_key, 0, 1'000'000));
    RELCAM_TRY(kind, m.required<std::string>("fault"));
    const std::string other = camera ? "stall" : "timeout";
    if (kind == "unplug") {
      f.kind = SimFault::Kind::kUnplug;
    } else if (kind == other) {
      f.kind = camera ? SimFault::Kind::kStall : SimFault::Kind::kTimeout;
    } else {
      return std::unexpected(
          fn.find("fault")->error(fmt::format("fault '{}': unplug or {}", kind, other)));
    }
    f.at = static_cast<int>(at);
    if (f.at == 0 && f.kind != SimFault::Kind::kUnplug) {
      return std::unexpected(fn.find(at_key)->error(fmt::format(
          "{} = 0 (before the first {}) is for an unplug only: a {} needs a device to talk to",
          at_key, camera ? "capture" : "move", kind)));
    }
    if (f.kind == SimFault::Kind::kUnplug) {
      if (const Node* dn = fn.find("for_s")) {
        RELCAM_TRY(d, m.required<double>("for_s"));
        if (auto r = checkRange(*dn, "for_s", d, 0, 1e6); !r) return std::unexpected(r.error());
        f.duration = std::chrono::duration_cast<Clock::Duration>(std::chrono::duration<double>(d));
      }
      if (!camera) {
        RELCAM_TRY(pc, m.optional<bool>("power_cycled", false));
        f.power_cycled = pc;
      }
    } else {
      RELCAM_TRY(count, m.optionalInteger("count", 1, 1, 1000));
      f.count = static_cast<int>(count);
    }
    if (auto fin = m.finish(); !fin) return std::unexpected(fin.error());
    out.push_back(f);
  }
  return out;
}

/// camera.sim.scene.lens; the focal length and principal point default to the camera's
/// hfov_deg and image centre.
Expected<lens::Lens> parseLens(const Node& n, int w, int h, double hfov_deg) {
  RELCAM_TRY(m, MapReader::of(n, "camera.sim.scene.lens"));
  RELCAM_TRY(model, m.optional<std::string>("model", "brown-conrady"));
  lens::Lens l;
  if (model == "brown-conrady") {
    l = lens::Lens::pinhole(w, h, degToRad(hfov_deg));
    auto& b = l.brown;
    RELCAM_TRY(fx, m.optional<double>("fx", b.fx));
    RELCAM_TRY(fy, m.optional<double>("fy", fx));
    RELCAM_TRY(cx, m.optional<double>("cx", b.cx));
    RELCAM_TRY(cy, m.optional<double>("cy", b.cy));
    RELCAM_TRY(k1, m.optional<double>("k1", 0.0));
    RELCAM_TRY(k2, m.optional<double>("k2", 0.0));
    RELCAM_TRY(k3, m.optional<double>("k3", 0.0));
    RELCAM_TRY(p1, m.optional<double>("p1", 0.0));
    RELCAM_TRY(p2, m.optional<double>("p2", 0.0));
    if (!(fx > 0 && fy > 0)) return std::unexpected(n.error("fx and fy must be > 0"));
    b = {fx, fy, cx, cy, k1, k2, k3, p1, p2};
  } else if (model == "fisheye") {
    l = lens::Lens::equidistant(w, h, degToRad(hfov_deg));
    auto& f = l.fisheye;
    RELCAM_TRY(ff, m.optional<double>("f", f.f));
    RELCAM_TRY(cx, m.optional<double>("cx", f.cx));
    RELCAM_TRY(cy, m.optional<double>("cy", f.cy));
    RELCAM_TRY(k1, m.optional<double>("k1", 0.0));
    RELCAM_TRY(k2, m.optional<double>("k2", 0.0));
    RELCAM_TRY(k3, m.optional<double>("k3", 0.0));
    RELCAM_TRY(k4, m.optional<double>("k4", 0.0));
    RELCAM_TRY(mt, m.optional<double>("max_theta_deg", 180.0));
    if (!(ff > 0)) return std::unexpected(n.error("f must be > 0"));
    if (auto r = checkRange(n, "max_theta_deg", mt, 1, 180); !r) return std::unexpected(r.error());
    f.f = ff, f.cx = cx, f.cy = cy, f.k1 = k1, f.k2 = k2, f.k3 = k3, f.k4 = k4;
    f.max_theta = degToRad(mt);
  } else {
    return std::unexpected(
        n.find("model")->error(fmt::format("lens model '{}': brown-conrady or fisheye", model)));
  }
  if (auto f = m.finish(); !f) return std::unexpected(f.error());
  // The image centre must see through the lens (a lens that folds there is a typo).
  if (!l.unproject({0.5 * w, 0.5 * h})) {
    return std::unexpected(n.error("the lens has no ray at the image centre"));
  }
  return l;
}

Expected<SceneOptions> parseScene(const Node& n, const SimCameraOptions& cam,
                                  std::string& near_name) {
  RELCAM_TRY(m, MapReader::of(n, "camera.sim.scene"));
  SceneOptions o;
  o.width = cam.width;
  o.height = cam.height;
  o.reference_exposure_us = cam.reference_exposure_us;
  o.lens = lens::Lens::pinhole(cam.width, cam.height, degToRad(cam.hfov_deg));
  if (const Node* ln = m.optional("lens")) {
    RELCAM_TRY(l, parseLens(*ln, cam.width, cam.height, cam.hfov_deg));
    o.lens = l;
  }
  if (const Node* kn = m.optional("kinematics")) {
    RELCAM_TRY(k, parseKinematics(*kn));
    o.kinematics = k;
  }
  if (const Node* dn = m.optional("dolly_direction")) {
    RELCAM_TRY(d, triple(*dn));
    const Eigen::Vector3d v(d[0], d[1], d[2]);
    if (!(v.allFinite() && v.norm() > 1e-9)) {
      return std::unexpected(dn->error("dolly_direction: a non-zero [x, y, z] (world frame)"));
    }
    o.dolly_direction = v.normalized();
  }
  RELCAM_TRY(near, m.optional<std::string>("near", "room"));
  if (near == "room") {
    o.near = NearGeometry::defaultRoom();
  } else if (near != "none") {
    return std::unexpected(n.find("near")->error(fmt::format("near '{}': room or none", near)));
  }
  near_name = near;
  RELCAM_TRY(spa, m.optionalInteger("samples_per_axis", 2, 1, 16));
  o.samples_per_axis = static_cast<int>(spa);
  RELCAM_TRY(threads, m.optionalInteger("threads", 0, 0, 256));
  o.threads = static_cast<int>(threads);
  if (const Node* vn = m.optional("vignetting")) {
    RELCAM_TRY(v, MapReader::of(*vn, "camera.sim.scene.vignetting"));
    RELCAM_TRY(p, v.optional<double>("cos_power", 4.0));
    if (auto r = checkRange(*vn, "cos_power", p, 0, 8); !r) return std::unexpected(r.error());
    o.vignetting_cos_power = p;
    if (const Node* pn = v.optional("poly")) {
      RELCAM_TRY(a, triple(*pn));
      o.vignetting_poly = a;
    }
    if (auto f = v.finish(); !f) return std::unexpected(f.error());
  }
  if (const Node* nn = m.optional("noise")) {
    RELCAM_TRY(v, MapReader::of(*nn, "camera.sim.scene.noise"));
    RELCAM_TRY(rd, v.optional<double>("read", 0.0));
    RELCAM_TRY(sh, v.optional<double>("shot", 0.0));
    RELCAM_TRY(seed, v.optionalInteger("seed", 1, 0, std::numeric_limits<long long>::max()));
    if (auto f = v.finish(); !f) return std::unexpected(f.error());
    if (auto r = checkRange(*nn, "read", rd, 0, 1); !r) return std::unexpected(r.error());
    if (auto r = checkRange(*nn, "shot", sh, 0, 1); !r) return std::unexpected(r.error());
    o.read_noise = rd;
    o.shot_noise = sh;
    o.noise_seed = static_cast<std::uint64_t>(seed);
  }
  if (const Node* bn = m.optional("motion_blur")) {
    RELCAM_TRY(v, MapReader::of(*bn, "camera.sim.scene.motion_blur"));
    RELCAM_TRY(bp, v.optional<double>("pan_deg", 0.0));
    RELCAM_TRY(bt, v.optional<double>("tilt_deg", 0.0));
    RELCAM_TRY(bs, v.optionalInteger("samples", 16, 1, 1024));
    if (auto f = v.finish(); !f) return std::unexpected(f.error());
    if (auto r = checkRange(*bn, "pan_deg", bp, -90, 90); !r) return std::unexpected(r.error());
    if (auto r = checkRange(*bn, "tilt_deg", bt, -90, 90); !r) return std::unexpected(r.error());
    o.blur = {bp, bt, static_cast<int>(bs)};
  }
  if (auto f = m.finish(); !f) return std::unexpected(f.error());
  return o;
}

}  // namespace

Expected<RigConfig> parseRigConfig(std::string_view text, std::string file_name) {
  RELCAM_TRY(root, yaml::parseString(text, file_name));
  RigConfig c;
  c.source = file_name;
  RELCAM_TRY(top, MapReader::of(root, "rig config"));
  RELCAM_TRY(name, top.required<std::string>("name"));
  c.name = name;

  // mount
  RELCAM_TRY(mount_node, top.required("mount"));
  RELCAM_TRY(mm, MapReader::of(*mount_node, "mount"));
  RELCAM_TRY(driver, mm.required<std::string>("driver"));
  if (driver != "sim" && driver != "maestro") {
    return std::unexpected(mount_node->find("driver")->error(
        fmt::format("mount driver '{}': sim or maestro", driver)));
  }
  c.mount_driver = driver;
  RELCAM_TRY(settle, mm.optionalInteger("settle_ms", 300, 0, 60000));
  RELCAM_TRY(poll, mm.optionalInteger("poll_ms", 20, 10, 1000));
  RELCAM_TRY(tf, mm.optional<double>("timeout_factor", 2.0));
  RELCAM_TRY(tm, mm.optionalInteger("timeout_margin_ms", 1000, 0, 600000));
  if (auto r = checkRange(*mount_node, "timeout_factor", tf, 1.0, 100.0); !r) {
    return std::unexpected(r.error());
  }
  RELCAM_TRY(approach, mm.optional<double>("approach_deg", 0.0));
  if (auto r = checkRange(*mount_node, "approach_deg", approach, 0.0, 20.0); !r) {
    return std::unexpected(r.error());
  }
  c.approach_deg = approach;
  c.mount.settle = std::chrono::milliseconds(settle);
  c.mount.poll = std::chrono::milliseconds(poll);
  c.mount.timeout_factor = tf;
  c.mount.timeout_margin = std::chrono::milliseconds(tm);

  if (const Node* mn = mm.optional("maestro")) {
    RELCAM_TRY(m, MapReader::of(*mn, "mount.maestro"));
    RELCAM_TRY(serial, m.optional<std::string>("serial", ""));
    c.maestro_serial = serial;
    if (const Node* model = m.optional("model")) {
      RELCAM_TRY(s, yaml::asString(*model));
      auto md = maestro::modelFromName(s);
      if (!md) {
        return std::unexpected(
            model->error(fmt::format("model '{}': micro6, mini12, mini18 or mini24", s)));
      }
      c.maestro_model = *md;
      c.maestro_model_set = true;
    }
    RELCAM_TRY(st, m.optionalInteger("serial_timeout_ms", 0, 0, 655350));
    if (st % 10 != 0) {
      return std::unexpected(
          mn->find("serial_timeout_ms")->error("serial_timeout_ms must be a multiple of 10"));
    }
    if (st > 0) c.mount.maestro.serial_timeout_ms = static_cast<std::uint32_t>(st);
    RELCAM_TRY(tt, m.optionalInteger("transfer_timeout_ms", 5000, 10, 60000));
    c.mount.maestro.transfer_timeout = std::chrono::milliseconds(tt);
    if (auto f = m.finish(); !f) return std::unexpected(f.error());
  }
  if (const Node* sn = mm.optional("sim")) {
    RELCAM_TRY(m, MapReader::of(*sn, "mount.sim"));
    RELCAM_TRY(b, m.optional<double>("backlash_deg", 0.0));
    RELCAM_TRY(nz, m.optional<double>("noise_deg", 0.0));
    RELCAM_TRY(seed, m.optionalInteger("seed", 1, 0, std::numeric_limits<long long>::max()));
    if (const Node* fn = m.optional("faults")) {
      if (driver != "sim") return std::unexpected(fn->error("faults need mount driver sim"));
      RELCAM_TRY(faults, parseFaults(*fn, false));
      c.sim_mount_faults = std::move(faults);
    }
    if (auto f = m.finish(); !f) return std::unexpected(f.error());
    if (auto r = checkRange(*sn, "backlash_deg", b, 0, 10); !r) return std::unexpected(r.error());
    if (auto r = checkRange(*sn, "noise_deg", nz, 0, 10); !r) return std::unexpected(r.error());
    c.sim_mount.backlash_deg = b;
    c.sim_mount.noise_deg = nz;
    c.sim_mount.seed = static_cast<std::uint64_t>(seed);
  }
  c.sim_mount.model = c.maestro_model;
  const int max_channel = maestro::modelInfo(c.maestro_model).channels - 1;
  RELCAM_TRY(axes_node, mm.required("axes"));
  RELCAM_TRY(am, MapReader::of(*axes_node, "mount.axes"));
  RELCAM_TRY(pan_node, am.required("pan"));
  RELCAM_TRY(pan, parseAxis(*pan_node, "pan", max_channel, {}));
  RELCAM_TRY(tilt_node, am.required("tilt"));
  RELCAM_TRY(tilt, parseAxis(*tilt_node, "tilt", max_channel, {}));
  c.mount.pan = pan;
  c.mount.tilt = tilt;
  if (const Node* dn = am.optional("dolly")) {
    RELCAM_TRY(dolly, parseAxis(*dn, "dolly", max_channel, {}));
    c.mount.dolly = dolly;
  }
  if (auto f = am.finish(); !f) return std::unexpected(f.error());
  {
    std::vector<int> chans{c.mount.pan.channel, c.mount.tilt.channel};
    if (c.mount.dolly) chans.push_back(c.mount.dolly->channel);
    std::sort(chans.begin(), chans.end());
    if (std::adjacent_find(chans.begin(), chans.end()) != chans.end()) {
      return std::unexpected(axes_node->error("two axes use the same servo channel"));
    }
  }
  if (auto f = mm.finish(); !f) return std::unexpected(f.error());

  // camera
  RELCAM_TRY(cam_node, top.required("camera"));
  RELCAM_TRY(cm, MapReader::of(*cam_node, "camera"));
  RELCAM_TRY(cdriver, cm.required<std::string>("driver"));
  if (cdriver != "sim" && cdriver != "v4l2") {
    return std::unexpected(
        cam_node->find("driver")->error(fmt::format("camera driver '{}': sim or v4l2", cdriver)));
  }
  c.camera_driver = cdriver;
  RELCAM_TRY(w, cm.requiredInteger("width", 16, 16384));
  RELCAM_TRY(h, cm.requiredInteger("height", 16, 16384));
  RELCAM_TRY(fov, cm.required<double>("hfov_deg"));
  if (auto r = checkRange(*cam_node, "hfov_deg", fov, 1, 170); !r)
    return std::unexpected(r.error());
  c.camera.width = static_cast<int>(w);
  c.camera.height = static_cast<int>(h);
  c.camera.hfov_deg = fov;
  if (const Node* en = cm.optional("exposure")) {
    RELCAM_TRY(m, MapReader::of(*en, "camera.exposure"));
    RELCAM_TRY(t, m.optional<double>("time_us", 10000.0));
    RELCAM_TRY(g, m.optional<double>("gain", 1.0));
    RELCAM_TRY(wb, m.optional<double>("white_balance_k", 5500.0));
    if (auto f = m.finish(); !f) return std::unexpected(f.error());
    if (auto r = checkRange(*en, "time_us", t, 1, 60e6); !r) return std::unexpected(r.error());
    if (auto r = checkRange(*en, "gain", g, 0.01, 1000); !r) return std::unexpected(r.error());
    if (auto r = checkRange(*en, "white_balance_k", wb, 1000, 15000); !r) {
      return std::unexpected(r.error());
    }
    c.camera.exposure = {t, g, wb};
  }
  if (const Node* sn = cm.optional("sim")) {
    RELCAM_TRY(m, MapReader::of(*sn, "camera.sim"));
    RELCAM_TRY(fi, m.optionalInteger("frame_interval_ms", 33, 1, 10000));
    RELCAM_TRY(ref, m.optional<double>("reference_exposure_us", 10000.0));
    if (auto r = checkRange(*sn, "reference_exposure_us", ref, 1, 60e6); !r) {
      return std::unexpected(r.error());
    }
    c.camera.frame_interval = std::chrono::milliseconds(fi);
    c.camera.reference_exposure_us = ref;
    if (const Node* scene = m.optional("scene")) {
      RELCAM_TRY(so, parseScene(*scene, c.camera, c.sim_scene_near));
      c.sim_scene = std::move(so);
    }
    if (const Node* fn = m.optional("faults")) {
      if (cdriver != "sim") return std::unexpected(fn->error("faults need camera driver sim"));
      RELCAM_TRY(faults, parseFaults(*fn, true));
      c.sim_camera_faults = std::move(faults);
    }
    if (auto f = m.finish(); !f) return std::unexpected(f.error());
  }
  if (const Node* vn = cm.optional("v4l2")) {
    RELCAM_TRY(m, MapReader::of(*vn, "camera.v4l2"));
    RELCAM_TRY(dev, m.required<std::string>("device"));
    RELCAM_TRY(pf, m.optional<std::string>("pixel_format", "mjpeg"));
    if (auto f = m.finish(); !f) return std::unexpected(f.error());
    if (pf != "mjpeg" && pf != "yuyv") {
      return std::unexpected(vn->find("pixel_format")->error("pixel_format: mjpeg or yuyv"));
    }
    {
      // A device path, not any file: under /dev, absolute, without ".." (the open checks that
      // it is a video device).
      const std::filesystem::path p(dev);
      const bool dotdot = std::any_of(p.begin(), p.end(), [](const auto& e) { return e == ".."; });
      if (!dev.starts_with("/dev/") || dotdot || dev.find('\0') != std::string::npos) {
        return std::unexpected(vn->find("device")->error(
            fmt::format("device \"{}\": a video device under /dev (/dev/videoN, or better the "
                        "stable /dev/v4l/by-id/... link)",
                        dev)));
      }
    }
    c.camera_device = dev;
    c.camera_pixel_format = pf;
  } else if (cdriver == "v4l2") {
    return std::unexpected(cam_node->error("camera driver v4l2 needs a 'v4l2' section"));
  }
  if (auto f = cm.finish(); !f) return std::unexpected(f.error());
  if (auto f = top.finish(); !f) return std::unexpected(f.error());
  return c;
}

Expected<RigConfig> loadRigConfig(const std::filesystem::path& path) {
  auto text = readFile(path, yaml::Limits{}.max_bytes);
  if (!text) return std::unexpected(text.error());
  return parseRigConfig(*text, path.string());
}

nlohmann::json RigConfig::toJson() const {
  auto axis = [](const ServoAxisConfig& a) {
    return nlohmann::json{{"channel", a.channel},
                          {"pulse_at_zero_us", a.pulse_at_zero_us},
                          {"us_per_unit", a.us_per_unit},
                          {"min", a.limits.min},
                          {"max", a.limits.max},
                          {"min_pulse_us", a.min_pulse_us},
                          {"max_pulse_us", a.max_pulse_us},
                          {"max_speed", a.max_speed},
                          {"max_accel", a.max_accel},
                          {"park", a.park},
                          {"home", a.home}};
  };
  nlohmann::json axes{{"pan", axis(mount.pan)}, {"tilt", axis(mount.tilt)}};
  if (mount.dolly) axes["dolly"] = axis(*mount.dolly);
  nlohmann::json m{{"driver", mount_driver},
                   {"settle_ms", mount.settle.count()},
                   {"approach_deg", approach_deg},
                   {"axes", axes},
                   {"maestro",
                    {{"serial", maestro_serial},
                     {"model", maestro::modelConfigName(maestro_model)},
                     {"serial_timeout_ms", mount.maestro.serial_timeout_ms.value_or(0)}}}};
  if (mount_driver == "sim") {
    m["sim"] = {{"backlash_deg", sim_mount.backlash_deg},
                {"noise_deg", sim_mount.noise_deg},
                {"seed", sim_mount.seed}};
  }
  nlohmann::json cam{{"driver", camera_driver},
                     {"width", camera.width},
                     {"height", camera.height},
                     {"hfov_deg", camera.hfov_deg}};
  if (camera_driver == "v4l2") {
    cam["v4l2"] = {{"device", camera_device}, {"pixel_format", camera_pixel_format}};
  }
  if (camera_driver == "sim" && sim_scene) {
    nlohmann::json scene = sim_scene->toJson();
    scene["near"] = sim_scene_near;  // the name, not every face (ground-truth.json has those)
    cam["sim_scene"] = std::move(scene);
  }
  // Not the source path: resuming with the same configuration from another path must work.
  return {{"name", name}, {"mount", m}, {"camera", cam}};
}

std::function<std::optional<MountPose>()> Rig::truth() const {
  if (sim_mount == nullptr) return {};
  SimMount* m = sim_mount;
  return [m] { return std::optional<MountPose>(m->truePose()); };
}

Expected<void> Rig::writeGroundTruth(const std::filesystem::path& dir) const {
  if (!scene) return {};
  return rig::writeGroundTruth(*scene, dir);
}

Expected<Rig> makeRig(const RigConfig& config, Clock& clock, Environment environment) {
  Rig rig;
  if (config.mount_driver == "sim") {
    auto m = std::make_unique<SimMount>(clock, config.mount, config.sim_mount);
    rig.sim_mount = m.get();
    m->setFaults(config.sim_mount_faults);
    rig.mount = std::move(m);
  } else if (config.mount_driver == "maestro") {
    std::vector<std::uint16_t> pids;
    if (config.maestro_model_set)
      pids.push_back(maestro::modelInfo(config.maestro_model).product_id);
    rig.transport = std::make_unique<LibusbTransport>(config.maestro_serial, pids);
    ServoMountConfig mc = config.mount;
    mc.maestro.label = "maestro";
    rig.mount = std::make_unique<ServoMount>(*rig.transport, clock, mc, "maestro");
  } else {
    return fail(ErrorCode::kUnsupported, fmt::format("{}: mount driver '{}' is not in this build",
                                                     config.source, config.mount_driver));
  }
  if (config.camera_driver == "sim") {
    SimMount* sm = rig.sim_mount;
    std::function<MountPose()> attitude;
    if (sm != nullptr) {
      attitude = [sm] { return sm->truePose(); };
    } else {
      Mount* mt = rig.mount.get();  // a real head with a simulated camera: reported pose
      attitude = [mt] {
        auto s = mt->status();
        return s ? s->position : MountPose{};
      };
    }
    auto cam = std::make_unique<SimCamera>(clock, config.camera, environment, std::move(attitude));
    cam->setFaults(config.sim_camera_faults);
    if (config.sim_scene) {
      auto scene = std::make_shared<const SimScene>(*config.sim_scene, environment);
      cam->setRenderer([scene](const MountPose& axes, const Exposure& exposure) {
        return scene->render(axes, exposure);
      });
      rig.scene = std::move(scene);
    }
    rig.camera = std::move(cam);
  } else if (config.camera_driver == "v4l2") {
    rig.v4l2_io = std::make_unique<SystemV4l2Io>();
    V4l2CameraOptions vo;
    vo.device = config.camera_device;
    vo.width = config.camera.width;
    vo.height = config.camera.height;
    vo.mjpeg = config.camera_pixel_format == "mjpeg";
    vo.hfov_deg = config.camera.hfov_deg;
    vo.exposure = config.camera.exposure;
    rig.camera = std::make_unique<V4l2Camera>(*rig.v4l2_io, clock, vo);
  } else {
    return fail(ErrorCode::kUnsupported, fmt::format("{}: camera driver '{}' is not in this build",
                                                     config.source, config.camera_driver));
  }
  return rig;
}

}  // namespace relcam::rig
