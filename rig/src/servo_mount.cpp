#include "relcam/rig/servo_mount.h"

#include <fmt/format.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <limits>

namespace relcam::rig {

using namespace std::chrono_literals;

Expected<std::uint16_t> ServoAxisConfig::toQus(double units, std::string_view axis) const {
  if (!std::isfinite(units)) {
    return fail(ErrorCode::kInvalidArgument, fmt::format("{}: target is not a number", axis));
  }
  if (!limits.contains(units)) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("{} target {} is outside the soft limits [{}, {}]", axis, units,
                            limits.min, limits.max));
  }
  const double us = pulse_at_zero_us + units * us_per_unit;
  if (us < min_pulse_us || us > max_pulse_us) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("{} target {} needs a {:.2f} us pulse, outside the servo's range "
                            "[{}, {}] us",
                            axis, units, us, min_pulse_us, max_pulse_us));
  }
  const double qus = std::round(us * 4.0);
  if (qus < 1.0 || qus > 65535.0) {
    return fail(ErrorCode::kInvalidArgument, fmt::format("{}: pulse {} us out of range", axis, us));
  }
  return static_cast<std::uint16_t>(qus);
}

double ServoAxisConfig::fromQus(std::uint16_t qus) const {
  return (static_cast<double>(qus) / 4.0 - pulse_at_zero_us) / us_per_unit;
}

std::uint16_t ServoAxisConfig::maestroSpeed() const {
  if (max_speed <= 0.0) return 0;
  // units/s -> qus per 10 ms
  const double v = std::floor(max_speed * std::abs(us_per_unit) * 4.0 / 100.0);
  return static_cast<std::uint16_t>(std::clamp(v, 1.0, 65535.0));
}

std::uint8_t ServoAxisConfig::maestroAcceleration() const {
  if (max_accel <= 0.0) return 0;
  // units/s^2 -> qus/s^2 -> qus per (10 ms x 80 ms) = qus/s^2 x 0.0008 s^2
  const double a = std::floor(max_accel * std::abs(us_per_unit) * 4.0 * 0.0008);
  return static_cast<std::uint8_t>(std::clamp(a, 1.0, 255.0));
}

namespace {
MaestroOptions withChannels(MaestroOptions o, const ServoMountConfig& c) {
  auto add = [&](const ServoAxisConfig& a) {
    o.channels[a.channel] = MaestroChannelSettings{a.maestroSpeed(), a.maestroAcceleration()};
  };
  add(c.pan);
  add(c.tilt);
  if (c.dolly) add(*c.dolly);
  return o;
}
}  // namespace

ServoMount::ServoMount(UsbTransport& transport, Clock& clock, ServoMountConfig config,
                       std::string driver_name)
    : clock_(clock),
      config_(std::move(config)),
      maestro_(transport, withChannels(config_.maestro, config_)),
      driver_name_(std::move(driver_name)) {
  limits_.pan = config_.pan.limits;
  limits_.tilt = config_.tilt.limits;
  if (config_.dolly) limits_.dolly = config_.dolly->limits;
}

std::vector<ServoMount::AxisRef> ServoMount::axes() const {
  std::vector<AxisRef> a{{"pan", &config_.pan}, {"tilt", &config_.tilt}};
  if (config_.dolly) a.push_back({"dolly", &*config_.dolly});
  return a;
}

Expected<void> ServoMount::connect() { return maestro_.connect(); }

Expected<void> ServoMount::checkErrors(const maestro::Variables& v, std::string_view when) {
  if (v.errors == 0) return {};
  const std::string what = maestro::describeErrors(v.errors);
  auto cleared = maestro_.clearErrors();
  std::string msg =
      fmt::format("maestro reported error flags 0x{:04x} {}: {}", v.errors, when, what);
  if ((v.errors & maestro::kErrSerialTimeout) != 0) {
    msg += " (the dead-man switch fired: servos went to their home/error positions)";
  }
  msg += cleared ? "; flags cleared" : "; clearing them failed: " + cleared.error().message;
  return fail(ErrorCode::kIo, std::move(msg), EIO);
}

MountPose ServoMount::poseFrom(const maestro::Variables& v) const {
  auto pos = [&](const ServoAxisConfig& a) {
    return a.fromQus(v.servos.at(static_cast<std::size_t>(a.channel)).position);
  };
  MountPose p{pos(config_.pan), pos(config_.tilt), std::nullopt};
  if (config_.dolly) p.dolly_mm = pos(*config_.dolly);
  return p;
}

Expected<void> ServoMount::freeze() {
  auto v = maestro_.readVariables();
  if (!v) return std::unexpected(v.error());
  for (const auto& a : axes()) {
    const auto ch = static_cast<std::size_t>(a.cfg->channel);
    if (auto r = maestro_.setTarget(a.cfg->channel, v->servos.at(ch).position); !r) return r;
  }
  return {};
}

Expected<MountPose> ServoMount::moveTo(const MountPose& target) {
  if (stop_.load()) {
    return fail(ErrorCode::kInvalidArgument,
                "the mount is emergency-stopped; clear the stop before moving");
  }
  std::vector<std::uint16_t> qus;
  const auto ax = axes();
  for (const auto& a : ax) {
    double units = 0.0;
    if (a.cfg == &config_.pan) {
      units = target.pan_deg;
    } else if (a.cfg == &config_.tilt) {
      units = target.tilt_deg;
    } else if (target.dolly_mm) {
      units = *target.dolly_mm;
    } else {
      qus.push_back(0);  // no dolly target: stays where it is (filled in below)
      continue;
    }
    auto q = a.cfg->toQus(units, a.name);
    if (!q) return std::unexpected(q.error());
    qus.push_back(*q);
  }
  if (auto r = maestro_.connect(); !r) return std::unexpected(r.error());
  auto before = maestro_.readVariables();
  if (!before) return std::unexpected(before.error());
  if (auto r = checkErrors(*before, "before the move"); !r) return std::unexpected(r.error());
  for (std::size_t i = 0; i < ax.size(); ++i) {
    if (qus[i] != 0) continue;
    const auto pos = before->servos.at(static_cast<std::size_t>(ax[i].cfg->channel)).position;
    if (pos != 0) {
      qus[i] = pos;
    } else {  // pulses off / unknown after power-up: go to the dolly's home
      auto q = ax[i].cfg->toQus(ax[i].cfg->home, ax[i].name);
      if (!q) return std::unexpected(q.error());
      qus[i] = *q;
    }
  }

  // Timeout from the slewing model, per axis.
  std::int64_t ticks = 0;
  for (std::size_t i = 0; i < ax.size(); ++i) {
    const auto& s = before->servos.at(static_cast<std::size_t>(ax[i].cfg->channel));
    ticks = std::max(ticks, maestro::slewTicks(s.position, qus[i], ax[i].cfg->maestroSpeed(),
                                               ax[i].cfg->maestroAcceleration()));
  }
  const auto timeout = std::chrono::duration_cast<Clock::Duration>(
                           std::chrono::milliseconds(maestro::Slew::kTickMs) *
                           static_cast<double>(ticks) * config_.timeout_factor) +
                       config_.timeout_margin;

  for (std::size_t i = 0; i < ax.size(); ++i) {
    if (auto r = maestro_.setTarget(ax[i].cfg->channel, qus[i]); !r) {
      return std::unexpected(r.error());
    }
  }
  const auto start = clock_.now();
  auto last_beat = start;
  const bool dead_man =
      config_.maestro.serial_timeout_ms.has_value() && *config_.maestro.serial_timeout_ms > 0;
  const auto beat_every =
      dead_man ? std::chrono::milliseconds(*config_.maestro.serial_timeout_ms / 2) : 0ms;
  auto beat = [&]() -> Expected<void> {
    if (dead_man && clock_.now() - last_beat >= beat_every) {
      last_beat = clock_.now();
      return maestro_.heartbeat();
    }
    return {};
  };
  maestro::Variables v;
  for (;;) {
    if (stop_.load()) {
      auto f = freeze();
      return fail(ErrorCode::kIo,
                  std::string("emergency stop during the move; axes frozen") +
                      (f ? "" : " (freezing failed: " + f.error().message + ")"),
                  ECANCELED);
    }
    auto r = maestro_.readVariables();
    if (!r) return std::unexpected(r.error());
    v = std::move(*r);
    if (auto e = checkErrors(v, "during the move"); !e) return std::unexpected(e.error());
    bool arrived = true;
    for (std::size_t i = 0; i < ax.size(); ++i) {
      if (v.servos.at(static_cast<std::size_t>(ax[i].cfg->channel)).position != qus[i]) {
        arrived = false;
      }
    }
    if (arrived) break;
    if (clock_.now() - start > timeout) {
      std::string detail;
      for (std::size_t i = 0; i < ax.size(); ++i) {
        const auto& s = v.servos.at(static_cast<std::size_t>(ax[i].cfg->channel));
        if (s.position != qus[i]) {
          detail += fmt::format(" {} at {} qus, target {} qus;", ax[i].name, s.position, qus[i]);
        }
      }
      return fail(
          ErrorCode::kIo,
          fmt::format("move did not arrive within {} ms (slewing model: {} ms):{} "
                      "channel stalled?",
                      std::chrono::duration_cast<std::chrono::milliseconds>(timeout).count(),
                      ticks * maestro::Slew::kTickMs, detail),
          ETIMEDOUT);
    }
    if (auto b = beat(); !b) return std::unexpected(b.error());
    clock_.sleepFor(config_.poll);
  }
  // Mechanical settle: the Maestro's position is the commanded pulse, not the shaft.
  const auto settle_end = clock_.now() + config_.settle;
  while (clock_.now() < settle_end) {
    if (stop_.load()) {
      return fail(ErrorCode::kIo, "emergency stop while settling", ECANCELED);
    }
    if (auto b = beat(); !b) return std::unexpected(b.error());
    clock_.sleepFor(std::min<Clock::Duration>(config_.poll, settle_end - clock_.now()));
  }
  return poseFrom(v);
}

Expected<MountStatus> ServoMount::status() {
  MountStatus s;
  s.emergency_stopped = stop_.load();
  if (auto r = maestro_.connect(); !r) return std::unexpected(r.error());
  auto v = maestro_.readVariables();
  if (!v) return std::unexpected(v.error());
  s.connected = true;
  // A channel at 0 qus has had no target since power-up (or was switched off): no position.
  s.position_known = true;
  for (const auto& a : axes()) {
    if (v->servos.at(static_cast<std::size_t>(a.cfg->channel)).position == 0) {
      s.position_known = false;
    }
  }
  if (s.position_known) s.position = poseFrom(*v);
  if (v->errors != 0) s.latched_errors = maestro::describeErrors(v->errors);
  return s;
}

Expected<MountPose> ServoMount::park() {
  MountPose p{config_.pan.park, config_.tilt.park, std::nullopt};
  if (config_.dolly) p.dolly_mm = config_.dolly->park;
  return moveTo(p);
}

Expected<MountPose> ServoMount::home() {
  MountPose p{config_.pan.home, config_.tilt.home, std::nullopt};
  if (config_.dolly) p.dolly_mm = config_.dolly->home;
  return moveTo(p);
}

}  // namespace relcam::rig
