// The Maestro driver against the fake Maestro: exact request bytes (shared/hardware.md
// section 1), the slewing model's timing, and the faults a real controller shows.

#include "relcam/rig/maestro.h"

#include <gtest/gtest.h>

#include <cerrno>
#include <cmath>

#include "relcam/rig/fake_maestro.h"

namespace relcam::rig {
namespace {

using namespace std::chrono_literals;
using maestro::Model;

ControlSetup setupOf(std::uint8_t type, std::uint8_t req, std::uint16_t value,
                     std::uint16_t index) {
  return ControlSetup{type, req, value, index};
}

TEST(MaestroProtocol, SetTargetSpeedAccelerationClearBytes) {
  ManualClock clock;
  FakeMaestro dev(clock, Model::kMicro6, "00112233");
  MaestroOptions opt;
  opt.channels[1] = {40, 0};
  opt.channels[2] = {0, 12};
  Maestro m(dev, opt);
  ASSERT_TRUE(m.connect());
  // connect() applies speed then acceleration for every configured channel, in channel order.
  auto log = dev.log();
  ASSERT_EQ(log.size(), 4u);
  EXPECT_EQ(log[0].setup, setupOf(0x40, 0x84, 40, 1));         // speed ch1
  EXPECT_EQ(log[1].setup, setupOf(0x40, 0x84, 0, 1 | 0x80));   // accel ch1
  EXPECT_EQ(log[2].setup, setupOf(0x40, 0x84, 0, 2));          // speed ch2
  EXPECT_EQ(log[3].setup, setupOf(0x40, 0x84, 12, 2 | 0x80));  // accel ch2
  for (const auto& t : log) EXPECT_EQ(t.length, 0);
  dev.clearLog();
  ASSERT_TRUE(m.setTarget(3, 6000));
  ASSERT_TRUE(m.clearErrors());
  ASSERT_TRUE(m.readVariables());
  log = dev.log();
  ASSERT_EQ(log.size(), 3u);
  EXPECT_EQ(log[0].setup, setupOf(0x40, 0x85, 6000, 3));
  EXPECT_EQ(log[1].setup, setupOf(0x40, 0x86, 0, 0));
  EXPECT_EQ(log[2].setup, setupOf(0xC0, 0x83, 0, 0));
  EXPECT_EQ(log[2].length, 140);  // Micro: the whole packed struct
  EXPECT_EQ(dev.servo(3).target, 6000);
}

TEST(MaestroProtocol, MiniReadsHeaderThenServoSettings) {
  ManualClock clock;
  FakeMaestro dev(clock, Model::kMini12);
  Maestro m(dev, {});
  ASSERT_TRUE(m.connect());
  ASSERT_TRUE(m.setTarget(11, 7000));
  clock.advance(10ms);
  dev.clearLog();
  auto v = m.readVariables();
  ASSERT_TRUE(v) << v.error().message;
  auto log = dev.log();
  ASSERT_EQ(log.size(), 2u);
  EXPECT_EQ(log[0].setup, setupOf(0xC0, 0x83, 0, 0));
  EXPECT_EQ(log[0].length, 8);
  EXPECT_EQ(log[1].setup, setupOf(0xC0, 0x87, 0, 0));
  EXPECT_EQ(log[1].length, 12 * 7);
  ASSERT_EQ(v->servos.size(), 12u);
  EXPECT_EQ(v->servos[11].target, 7000);
  EXPECT_EQ(v->servos[11].position, 7000);  // first target after power-up: no slewing
}

TEST(MaestroProtocol, ChannelOutOfRangeIsRefusedBeforeTheWire) {
  ManualClock clock;
  FakeMaestro dev(clock, Model::kMicro6);
  Maestro m(dev, {});
  ASSERT_TRUE(m.connect());
  dev.clearLog();
  auto r = m.setTarget(6, 6000);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(r.error().message.find("channel 6"), std::string::npos);
  EXPECT_TRUE(dev.log().empty());
}

TEST(MaestroProtocol, UnknownRequestStallsLikeTheDevice) {
  ManualClock clock;
  FakeMaestro dev(clock, Model::kMicro6);
  ASSERT_TRUE(dev.open());
  std::array<std::uint8_t, 0> none{};
  auto r = dev.control({0x40, 0x8A, 0, 0}, none, 100ms);  // SET_PWM: Mini only
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().status, UsbStatus::kPipe);
}

TEST(MaestroProtocol, SerialTimeoutParameterWrittenOnceThenHeartbeat) {
  ManualClock clock;
  FakeMaestro dev(clock, Model::kMicro6);
  MaestroOptions opt;
  opt.serial_timeout_ms = 1000;
  opt.channels[0] = {20, 0};
  {
    Maestro m(dev, opt);
    ASSERT_TRUE(m.connect());
    auto log = dev.log();
    ASSERT_GE(log.size(), 3u);
    EXPECT_EQ(log[0].setup, setupOf(0xC0, 0x81, 0, 6));  // GET_PARAMETER serial timeout
    EXPECT_EQ(log[0].length, 2);
    EXPECT_EQ(log[1].setup, setupOf(0x40, 0x82, 100, (2 << 8) | 6));  // 100 x 10 ms, 2 bytes
    EXPECT_EQ(log[2].setup, setupOf(0x40, 0x90, 0, 0));               // REINITIALIZE
    EXPECT_EQ(dev.parameter(6), 100);
    EXPECT_EQ(dev.eepromWrites(), 1);
  }
  // Reopen: the EEPROM already holds it, no second write.
  dev.close();
  Maestro m2(dev, opt);
  ASSERT_TRUE(m2.connect());
  EXPECT_EQ(dev.eepromWrites(), 1);
  // Heartbeats keep the dead-man switch quiet...
  ASSERT_TRUE(m2.setTarget(0, 6000));
  for (int i = 0; i < 10; ++i) {
    clock.advance(500ms);
    ASSERT_TRUE(m2.heartbeat());
  }
  EXPECT_EQ(dev.errors(), 0);
  // ...and silence fires it: serial-timeout bit latched, servo sent home (0 = pulses off).
  dev.setHome(0, 5000);
  clock.advance(1010ms);
  auto v = m2.readVariables();
  ASSERT_TRUE(v);
  EXPECT_EQ(v->errors, maestro::kErrSerialTimeout);
  EXPECT_EQ(v->servos[0].target, 5000);
  EXPECT_EQ(maestro::describeErrors(v->errors), "serial timeout");
  ASSERT_TRUE(m2.clearErrors());
  EXPECT_EQ(dev.errors(), 0);
}

TEST(MaestroErrors, DecodesEveryBit) {
  EXPECT_EQ(maestro::describeErrors(0), "none");
  EXPECT_EQ(maestro::describeErrors(maestro::kErrSerialOverrun | maestro::kErrScriptStack),
            "serial overrun, script stack error");
  EXPECT_EQ(maestro::describeErrors(1u << 12), "bit 12");
}

// --- slewing model -------------------------------------------------------------------------

TEST(MaestroSlew, SpeedOnlyIsLinear) {
  // 6000 -> 7000 qus at 40 qus per 10 ms: 25 ticks.
  EXPECT_EQ(maestro::slewTicks(6000, 7000, 40, 0), 25);
  EXPECT_EQ(maestro::slewTicks(7000, 6000, 40, 0), 25);
  // Speed 1 over 1 -> 2 ms (4000 qus): 4000 ticks = 40 s, as the user's guide says.
  EXPECT_EQ(maestro::slewTicks(4000, 8000, 1, 0), 4000);
  // Unlimited: one tick.
  EXPECT_EQ(maestro::slewTicks(4000, 8000, 0, 0), 1);
}

TEST(MaestroSlew, AccelerationGivesTriangleAndTrapezoid) {
  // a = 8: speed grows 1 qus/tick per tick. Continuous triangle: t = 2 sqrt(D / a') with
  // a' = 1 qus/tick^2; D = 400 -> 40 ticks. The discrete firmware rule lands within 2 ticks.
  const auto tri = maestro::slewTicks(6000, 6400, 0, 8);
  EXPECT_NEAR(static_cast<double>(tri), 40.0, 2.0);
  // With a speed cap of 5 qus/tick: ramp 5 ticks each way (12.5 qus each), cruise
  // (400 - 25) / 5 = 75 ticks: about 85.
  const auto trap = maestro::slewTicks(6000, 6400, 5, 8);
  EXPECT_NEAR(static_cast<double>(trap), 85.0, 2.0);
  // Acceleration 1 over 1 -> 2 ms: continuous 2 sqrt(4000 * 8) = 358 ticks (~3.6 s; the guide
  // says "about 3 s"). The firmware rule starts braking when v^2 / 2a >= distance, which
  // undershoots the discrete stopping distance, and the last step is clamped to the target:
  // the discrete model arrives within 3 % of the continuous figure, a little early.
  const auto slow = maestro::slewTicks(4000, 8000, 0, 1);
  EXPECT_NEAR(static_cast<double>(slow), 357.8, 0.03 * 357.8);
  EXPECT_LE(slow, 358);
}

TEST(MaestroSlew, NeverOvershootsAndSpeedStaysCapped) {
  maestro::Slew s;
  s.setPosition(6000);
  std::uint16_t last = 6000;
  for (int i = 0; i < 200; ++i) {
    s.tick(6400, 5, 8);
    EXPECT_LE(s.position(), 6400);
    EXPECT_GE(s.position(), last);
    EXPECT_LE(s.position() - last, 5);
    last = s.position();
  }
  EXPECT_EQ(last, 6400);
}

TEST(MaestroSlew, FakeAdvancesOnTheInjectedClock) {
  ManualClock clock;
  FakeMaestro dev(clock, Model::kMicro6);
  MaestroOptions opt;
  opt.channels[0] = {40, 0};
  Maestro m(dev, opt);
  ASSERT_TRUE(m.connect());
  ASSERT_TRUE(m.setTarget(0, 6000));  // from power-up: jumps
  clock.advance(10ms);
  EXPECT_EQ(dev.servo(0).position, 6000);
  ASSERT_TRUE(m.setTarget(0, 7000));
  clock.advance(100ms);  // 10 ticks x 40
  EXPECT_EQ(dev.servo(0).position, 6400);
  clock.advance(140ms);
  EXPECT_EQ(dev.servo(0).position, 6960);
  clock.advance(10ms);
  EXPECT_EQ(dev.servo(0).position, 7000);
  auto v = m.readVariables();
  ASSERT_TRUE(v);
  EXPECT_EQ(v->servos[0], (maestro::ServoStatus{7000, 7000, 40, 0}));
}

// --- faults --------------------------------------------------------------------------------

TEST(MaestroFaults, MissingAtStartThenPluggedIn) {
  ManualClock clock;
  FakeMaestro dev(clock, Model::kMicro6, "00ABCDEF");
  dev.unplug();
  MaestroOptions opt;
  opt.label = "maestro";
  opt.channels[0] = {10, 3};
  Maestro m(dev, opt);
  auto r = m.connect();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kIo);
  EXPECT_EQ(r.error().sys_errno, ENOENT);
  EXPECT_NE(r.error().message.find("plugged in"), std::string::npos);
  dev.replug(true);
  ASSERT_TRUE(m.connect());
  EXPECT_EQ(dev.servo(0).speed, 10);
  EXPECT_EQ(dev.servo(0).acceleration, 3);
}

TEST(MaestroFaults, UnplugFailsTheCommandThenReopensAndReappliesSettings) {
  ManualClock clock;
  FakeMaestro dev(clock, Model::kMicro6, "00ABCDEF");
  MaestroOptions opt;
  opt.channels[0] = {25, 4};
  opt.channels[1] = {30, 0};
  Maestro m(dev, opt);
  ASSERT_TRUE(m.connect());
  EXPECT_EQ(m.openCount(), 1);
  dev.unplug();
  auto r = m.setTarget(0, 6000);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().sys_errno, ENODEV);
  EXPECT_NE(r.error().message.find("unplugged"), std::string::npos);
  EXPECT_NE(r.error().message.find("00ABCDEF"), std::string::npos);
  EXPECT_FALSE(m.connected());
  // Still away: a clear "not found".
  auto r2 = m.setTarget(0, 6000);
  ASSERT_FALSE(r2);
  EXPECT_EQ(r2.error().sys_errno, ENOENT);
  // Back after a power cycle: the RAM speeds were lost, the driver puts them back.
  dev.replug(true);
  EXPECT_EQ(dev.servo(0).speed, 0);
  dev.clearLog();
  ASSERT_TRUE(m.setTarget(0, 6000));
  EXPECT_EQ(m.openCount(), 2);
  EXPECT_EQ(dev.servo(0).speed, 25);
  EXPECT_EQ(dev.servo(0).acceleration, 4);
  EXPECT_EQ(dev.servo(1).speed, 30);
  const auto log = dev.log();
  ASSERT_EQ(log.size(), 5u);  // 4 settings, then the target
  EXPECT_EQ(log.back().setup, setupOf(0x40, 0x85, 6000, 0));
}

TEST(MaestroFaults, TimeoutIsReportedAndTheNextTransferWorks) {
  ManualClock clock;
  FakeMaestro dev(clock, Model::kMicro6);
  Maestro m(dev, {});
  ASSERT_TRUE(m.connect());
  dev.failNextTransfers(1);
  auto r = m.readVariables();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().sys_errno, ETIMEDOUT);
  EXPECT_TRUE(m.connected());  // a timeout does not drop the handle
  EXPECT_TRUE(m.readVariables());
}

TEST(MaestroFaults, NotAMaestroIsRefused) {
  class OtherDevice final : public UsbTransport {
   public:
    UsbResult<UsbDeviceInfo> open() override {
      open_ = true;
      return UsbDeviceInfo{0x1ffb, 0x00b3, "x"};  // a Pololu product that is not a Maestro
    }
    void close() override { open_ = false; }
    bool isOpen() const override { return open_; }
    UsbResult<std::size_t> control(const ControlSetup&, std::span<std::uint8_t>,
                                   std::chrono::milliseconds) override {
      return 0;
    }
    bool open_ = false;
  } other;
  Maestro m(other, {});
  auto r = m.connect();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kUnsupported);
  EXPECT_FALSE(other.isOpen());
}

}  // namespace
}  // namespace relcam::rig
