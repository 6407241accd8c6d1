#include "relcam/rig/sim_mount.h"

#include <cmath>
#include <cstring>
#include <numbers>

namespace relcam::rig {

SimMount::SimMount(Clock& clock, ServoMountConfig config, SimMountOptions options)
    : clock_(clock),
      options_(std::move(options)),
      device_(std::make_unique<FakeMaestro>(clock, options_.model, options_.serial)),
      mount_(*device_, clock, std::move(config), "sim") {}

namespace {

std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// A standard normal deviate that is a pure function of (seed, axis, pose): the same target
/// lands on the same true angles in every run, so a capture resumed after a crash photographs
/// exactly what the uninterrupted one did, while different targets (shots) get independent
/// errors (Box-Muller on two hashed uniforms).
double hashedNormal(std::uint64_t seed, int axis, const MountPose& pose) {
  std::uint64_t h = splitmix64(seed + static_cast<std::uint64_t>(axis));
  for (double v : {pose.pan_deg, pose.tilt_deg, pose.dolly_mm.value_or(0.0)}) {
    std::uint64_t bits = 0;
    std::memcpy(&bits, &v, sizeof bits);
    h = splitmix64(h ^ bits);
  }
  const std::uint64_t h2 = splitmix64(h);
  const double u1 = (static_cast<double>(h >> 11) + 0.5) * 0x1.0p-53;
  const double u2 = static_cast<double>(h2 >> 11) * 0x1.0p-53;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

}  // namespace

void SimMount::settleTruth(const MountPose& reported) {
  std::scoped_lock lock(mutex_);
  auto axis = [&](int i, double now, double before) {
    if (has_last_ && now != before) dir_[i] = now > before ? 1 : -1;
    double v = now - 0.5 * options_.backlash_deg * dir_[i];
    if (options_.noise_deg > 0.0)
      v += options_.noise_deg * hashedNormal(options_.seed, i, reported);
    return v;
  };
  truth_.pan_deg = axis(0, reported.pan_deg, last_.pan_deg);
  truth_.tilt_deg = axis(1, reported.tilt_deg, last_.tilt_deg);
  if (reported.dolly_mm) {
    truth_.dolly_mm = axis(2, *reported.dolly_mm, last_.dolly_mm.value_or(*reported.dolly_mm));
  }
  last_ = reported;
  has_last_ = true;
}

void SimMount::setFaults(std::vector<SimFault> faults) {
  std::vector<SimFault> now;
  {
    std::scoped_lock lock(mutex_);
    faults_ = std::move(faults);
    now = faultsAt(faults_, 0);
  }
  applyFaults(now);  // at_move 0: the controller is not plugged in when the rig is built
}

void SimMount::fireFaults() {
  std::vector<SimFault> due;
  {
    std::scoped_lock lock(mutex_);
    due = faultsAt(faults_, ++moves_);
  }
  applyFaults(due);
}

void SimMount::applyFaults(const std::vector<SimFault>& due) {
  for (const SimFault& f : due) {
    if (f.kind == SimFault::Kind::kTimeout) {
      device_->failNextTransfers(f.count);
    } else if (f.kind == SimFault::Kind::kUnplug) {
      device_->unplug();
      std::scoped_lock lock(mutex_);
      unplugged_ = true;
      power_cycled_ = f.power_cycled;
      replug_at_.reset();
      if (f.duration) replug_at_ = clock_.now() + *f.duration;
    }
  }
}

void SimMount::replugIfDue() {
  bool power_cycled = false;
  {
    std::scoped_lock lock(mutex_);
    if (!unplugged_ || !replug_at_ || clock_.now() < *replug_at_) return;
    unplugged_ = false;
    replug_at_.reset();
    power_cycled = power_cycled_;
  }
  device_->replug(power_cycled);
}

Expected<void> SimMount::connect() {
  replugIfDue();
  return mount_.connect();
}

Expected<MountStatus> SimMount::status() {
  replugIfDue();
  return mount_.status();
}

Expected<MountPose> SimMount::moveTo(const MountPose& target) {
  fireFaults();
  replugIfDue();
  auto r = mount_.moveTo(target);
  if (r) settleTruth(*r);
  return r;
}

Expected<MountPose> SimMount::park() {
  replugIfDue();
  auto r = mount_.park();
  if (r) settleTruth(*r);
  return r;
}

Expected<MountPose> SimMount::home() {
  replugIfDue();
  auto r = mount_.home();
  if (r) settleTruth(*r);
  return r;
}

MountPose SimMount::truePose() const {
  std::scoped_lock lock(mutex_);
  return truth_;
}

}  // namespace relcam::rig
