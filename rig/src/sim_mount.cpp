#include "relcam/rig/sim_mount.h"

namespace relcam::rig {

SimMount::SimMount(Clock& clock, ServoMountConfig config, SimMountOptions options)
    : options_(std::move(options)),
      device_(std::make_unique<FakeMaestro>(clock, options_.model, options_.serial)),
      mount_(*device_, clock, std::move(config), "sim"),
      rng_(options_.seed) {}

void SimMount::settleTruth(const MountPose& reported) {
  std::scoped_lock lock(mutex_);
  std::normal_distribution<double> noise(0.0, options_.noise_deg);
  auto axis = [&](int i, double now, double before) {
    if (has_last_ && now != before) dir_[i] = now > before ? 1 : -1;
    double v = now - 0.5 * options_.backlash_deg * dir_[i];
    if (options_.noise_deg > 0.0) v += noise(rng_);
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

Expected<MountPose> SimMount::moveTo(const MountPose& target) {
  auto r = mount_.moveTo(target);
  if (r) settleTruth(*r);
  return r;
}

Expected<MountPose> SimMount::park() {
  auto r = mount_.park();
  if (r) settleTruth(*r);
  return r;
}

Expected<MountPose> SimMount::home() {
  auto r = mount_.home();
  if (r) settleTruth(*r);
  return r;
}

MountPose SimMount::truePose() const {
  std::scoped_lock lock(mutex_);
  return truth_;
}

}  // namespace relcam::rig
