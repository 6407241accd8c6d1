// ServoMount over the fake Maestro: mapping, limits, timing against the slewing model, settle,
// and the faults a move can meet (unplug mid-move, latched flags, a stalled channel, e-stop).

#include <gtest/gtest.h>

#include <cerrno>
#include <cmath>

#include "relcam/rig/fake_maestro.h"
#include "relcam/rig/servo_mount.h"
#include "relcam/rig/sim_mount.h"

namespace relcam::rig {
namespace {

using namespace std::chrono_literals;

ServoMountConfig headConfig() {
  ServoMountConfig c;
  c.pan.channel = 0;
  c.pan.pulse_at_zero_us = 1500;
  c.pan.us_per_unit = 1000.0 / 180.0;  // 500..2500 us over -180..180 deg
  c.pan.limits = {-180, 180};
  c.pan.max_speed = 90;  // deg/s -> 90 * 5.556 * 4 / 100 = 20 qus/tick
  c.pan.max_accel = 0;
  c.tilt.channel = 1;
  c.tilt.pulse_at_zero_us = 1500;
  c.tilt.us_per_unit = -10.0;  // reversed servo
  c.tilt.limits = {-90, 90};
  c.tilt.max_speed = 60;  // 60 * 10 * 4 / 100 = 24 qus/tick
  c.tilt.park = -90;
  c.settle = 300ms;
  c.poll = 20ms;
  return c;
}

TEST(ServoAxis, PulseMappingRoundTripsAndUnits) {
  const auto c = headConfig();
  EXPECT_EQ(*c.pan.toQus(0, "pan"), 6000);
  EXPECT_EQ(*c.pan.toQus(180, "pan"), 10000);
  EXPECT_EQ(*c.tilt.toQus(45, "tilt"), 4200);  // 1500 - 450 us
  EXPECT_NEAR(c.tilt.fromQus(4200), 45.0, 1e-12);
  EXPECT_NEAR(c.pan.fromQus(*c.pan.toQus(33.3, "pan")), 33.3, 0.25 / 4 / (1000.0 / 180.0) + 1e-9);
  EXPECT_EQ(c.pan.maestroSpeed(), 20);
  EXPECT_EQ(c.tilt.maestroSpeed(), 24);
  ServoAxisConfig a = c.tilt;
  a.max_accel = 100;  // 100 deg/s^2 * 40 qus/deg * 0.0008 = 3.2 -> 3 (never above the limit)
  EXPECT_EQ(a.maestroAcceleration(), 3);
  a.max_accel = 1e6;
  EXPECT_EQ(a.maestroAcceleration(), 255);
  a.max_speed = 0.001;
  EXPECT_EQ(a.maestroSpeed(), 1);
}

TEST(ServoAxis, SoftLimitsAndPulseRangeAreRefused) {
  auto c = headConfig();
  auto r = c.tilt.toQus(91, "tilt");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("soft limits"), std::string::npos);
  c.tilt.max_pulse_us = 2000;
  auto p = c.tilt.toQus(-60, "tilt");  // needs 2100 us
  ASSERT_FALSE(p);
  EXPECT_NE(p.error().message.find("servo's range"), std::string::npos);
  EXPECT_FALSE(c.tilt.toQus(std::nan(""), "tilt"));
}

TEST(ServoMount, MoveTakesTheModelTimePlusSettle) {
  ManualClock clock;
  FakeMaestro dev(clock, maestro::Model::kMicro6);
  ServoMount m(dev, clock, headConfig());
  // First move from power-up: the Maestro jumps (position unknown); only settle counts.
  auto p0 = m.moveTo({0, 0, {}});
  ASSERT_TRUE(p0) << p0.error().message;
  const auto t0 = clock.now();
  // Pan 0 -> 90 deg: 2000 qus at 20 qus/tick = 100 ticks = 1.0 s; tilt 0 -> 30: 1200 qus at
  // 24 = 50 ticks. Arrival seen at the next 20 ms poll, then 300 ms settle.
  auto p = m.moveTo({90, 30, {}});
  ASSERT_TRUE(p) << p.error().message;
  const double dt = std::chrono::duration<double>(clock.now() - t0).count();
  EXPECT_GE(dt, 1.0 + 0.3);
  EXPECT_LE(dt, 1.0 + 0.3 + 0.021);
  EXPECT_NEAR(p->pan_deg, 90.0, 1e-9);
  EXPECT_NEAR(p->tilt_deg, 30.0, 1e-9);
  EXPECT_FALSE(p->dolly_mm);
  EXPECT_EQ(dev.servo(0).speed, 20);  // applied on connect
  EXPECT_EQ(dev.servo(1).target, 4800);
}

TEST(ServoMount, SoftLimitRefusedBeforeAnythingMoves) {
  ManualClock clock;
  FakeMaestro dev(clock, maestro::Model::kMicro6);
  ServoMount m(dev, clock, headConfig());
  ASSERT_TRUE(m.moveTo({10, 10, {}}));
  dev.clearLog();
  auto r = m.moveTo({10, 95, {}});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  for (const auto& t : dev.log()) EXPECT_NE(t.setup.request, maestro::kSetTarget);
}

TEST(ServoMount, UnplugMidMoveFailsTheMoveAndTheNextMoveRecovers) {
  ManualClock clock;
  FakeMaestro dev(clock, maestro::Model::kMicro6, "00C0FFEE");
  ServoMount m(dev, clock, headConfig());
  ASSERT_TRUE(m.moveTo({0, 0, {}}));
  int polls = 0;
  dev.setTransferHook([&](const ControlSetup& s) {
    if (s.request == maestro::kGetVariables && ++polls == 10) dev.unplug();
  });
  auto r = m.moveTo({90, 0, {}});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().sys_errno, ENODEV);
  EXPECT_NE(r.error().message.find("00C0FFEE"), std::string::npos);
  dev.setTransferHook({});
  auto st = m.status();
  ASSERT_FALSE(st);  // still unplugged
  dev.replug(true);  // power-cycled: speeds lost, position unknown
  auto again = m.moveTo({90, 0, {}});
  ASSERT_TRUE(again) << again.error().message;
  EXPECT_NEAR(again->pan_deg, 90.0, 1e-9);
  EXPECT_EQ(dev.servo(0).speed, 20);  // re-applied after the reopen
  EXPECT_EQ(m.maestro().openCount(), 2);
}

TEST(ServoMount, LatchedErrorFailsTheMoveOnceAndIsCleared) {
  ManualClock clock;
  FakeMaestro dev(clock, maestro::Model::kMicro6);
  ServoMount m(dev, clock, headConfig());
  ASSERT_TRUE(m.moveTo({0, 0, {}}));
  dev.latchErrors(maestro::kErrSerialTimeout | maestro::kErrSerialProtocol);
  auto st = m.status();
  ASSERT_TRUE(st);
  EXPECT_EQ(st->latched_errors, "serial protocol error, serial timeout");
  auto r = m.moveTo({20, 0, {}});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("0x0030"), std::string::npos);
  EXPECT_NE(r.error().message.find("dead-man"), std::string::npos);
  EXPECT_NE(r.error().message.find("flags cleared"), std::string::npos);
  EXPECT_EQ(dev.errors(), 0);
  EXPECT_TRUE(m.moveTo({20, 0, {}}));
}

TEST(ServoMount, StalledChannelTimesOutWithTheModelBudget) {
  ManualClock clock;
  FakeMaestro dev(clock, maestro::Model::kMicro6);
  ServoMount m(dev, clock, headConfig());
  ASSERT_TRUE(m.moveTo({0, 0, {}}));
  dev.stallChannel(0, true);
  const auto t0 = clock.now();
  auto r = m.moveTo({45, 0, {}});  // 50 ticks = 0.5 s -> timeout 2 x 0.5 + 1 = 2 s
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().sys_errno, ETIMEDOUT);
  EXPECT_NE(r.error().message.find("pan at 6000 qus, target 7000 qus"), std::string::npos)
      << r.error().message;
  const double dt = std::chrono::duration<double>(clock.now() - t0).count();
  EXPECT_NEAR(dt, 2.0, 0.05);
}

TEST(ServoMount, EmergencyStopFreezesMidMove) {
  ManualClock clock;
  FakeMaestro dev(clock, maestro::Model::kMicro6);
  ServoMount m(dev, clock, headConfig());
  ASSERT_TRUE(m.moveTo({0, 0, {}}));
  int polls = 0;
  dev.setTransferHook([&](const ControlSetup& s) {
    if (s.request == maestro::kGetVariables && ++polls == 5) m.emergencyStop();
  });
  auto r = m.moveTo({90, 0, {}});
  dev.setTransferHook({});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().sys_errno, ECANCELED);
  const auto s = dev.servo(0);
  EXPECT_GT(s.position, 6000);
  EXPECT_LT(s.position, 10000);
  EXPECT_EQ(s.target, s.position);  // frozen where it was
  clock.advance(1s);
  EXPECT_EQ(dev.servo(0).position, s.position);
  EXPECT_FALSE(m.park());  // refused until cleared
  m.clearEmergencyStop();
  auto p = m.park();
  ASSERT_TRUE(p);
  EXPECT_NEAR(p->tilt_deg, -90.0, 1e-9);
}

TEST(ServoMount, DeadManHeartbeatDuringLongMoves) {
  ManualClock clock;
  FakeMaestro dev(clock, maestro::Model::kMicro6);
  auto c = headConfig();
  c.pan.max_speed = 5;  // 1 qus/tick: 0 -> 90 deg takes 20 s, far past the 1 s timeout
  c.maestro.serial_timeout_ms = 1000;
  ServoMount m(dev, clock, c);
  ASSERT_TRUE(m.moveTo({0, 0, {}}));
  auto r = m.moveTo({90, 0, {}});
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(dev.errors(), 0);
  EXPECT_EQ(dev.parameter(maestro::kParamSerialTimeout), 100);
}

TEST(ServoMount, DollyAxisOnAThirdChannel) {
  ManualClock clock;
  FakeMaestro dev(clock, maestro::Model::kMini12);
  auto c = headConfig();
  ServoAxisConfig d;
  d.channel = 5;
  d.pulse_at_zero_us = 1000;
  d.us_per_unit = 1.0;  // 1 us per mm
  d.limits = {0, 1000};
  d.max_speed = 250;  // mm/s
  c.dolly = d;
  ServoMount m(dev, clock, c);
  auto p = m.moveTo({0, 0, 500.0});
  ASSERT_TRUE(p) << p.error().message;
  ASSERT_TRUE(p->dolly_mm);
  EXPECT_NEAR(*p->dolly_mm, 500.0, 1e-9);
  EXPECT_EQ(dev.servo(5).target, 6000);
  EXPECT_FALSE(m.moveTo({0, 0, 1200.0}));
  // No dolly target: the dolly stays where it is.
  auto q = m.moveTo({10, 0, std::nullopt});
  ASSERT_TRUE(q);
  EXPECT_NEAR(*q->dolly_mm, 500.0, 1e-9);
}

TEST(SimMount, BacklashAndNoiseAreDeterministicGroundTruth) {
  ManualClock clock;
  SimMountOptions o;
  o.backlash_deg = 0.4;
  SimMount m(clock, headConfig(), o);
  ASSERT_TRUE(m.moveTo({0, 0, {}}));
  auto up = m.moveTo({30, 10, {}});
  ASSERT_TRUE(up);
  EXPECT_NEAR(m.truePose().pan_deg, up->pan_deg - 0.2, 1e-9);  // approached from below
  auto down = m.moveTo({20, 10, {}});
  ASSERT_TRUE(down);
  EXPECT_NEAR(m.truePose().pan_deg, down->pan_deg + 0.2, 1e-9);
  EXPECT_NEAR(m.truePose().tilt_deg, 10 - 0.2, 1e-9);  // tilt kept its last direction

  o.backlash_deg = 0;
  o.noise_deg = 0.05;
  SimMount a(clock, headConfig(), o), b(clock, headConfig(), o);
  ASSERT_TRUE(a.moveTo({5, 5, {}}));
  ASSERT_TRUE(b.moveTo({5, 5, {}}));
  EXPECT_EQ(a.truePose().pan_deg, b.truePose().pan_deg);
  EXPECT_NE(a.truePose().pan_deg, 5.0);
  EXPECT_LT(std::abs(a.truePose().pan_deg - 5.0), 0.5);
}

TEST(SimMount, FreshMountHasNoPositionUntilTheFirstMove) {
  // A Maestro channel reads 0 qus until its first target: that is no angle (it used to be
  // reported as pan -270 / tilt -135 through the pulse mapping).
  ManualClock clock;
  SimMount m(clock, headConfig(), {});
  auto s = m.status();
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_TRUE(s->connected);
  EXPECT_FALSE(s->position_known);
  ASSERT_TRUE(m.moveTo({12, -8, {}}));
  s = m.status();
  ASSERT_TRUE(s);
  EXPECT_TRUE(s->position_known);
  EXPECT_NEAR(s->position.pan_deg, 12, 0.125 / (1000.0 / 180.0));  // half a quarter-us
  EXPECT_NEAR(s->position.tilt_deg, -8, 0.01);
  // Parking is a position too.
  SimMount p(clock, headConfig(), {});
  ASSERT_TRUE(p.park());
  s = p.status();
  ASSERT_TRUE(s);
  EXPECT_TRUE(s->position_known);
  EXPECT_NEAR(s->position.tilt_deg, -90, 0.01);
}

}  // namespace
}  // namespace relcam::rig
