#pragma once
// Pololu Maestro native USB protocol: constants, the layout of the variables the device
// returns, and the firmware's slewing model. Figures from shared/hardware.md section 1
// (pololu-usb-sdk Maestro/protocol.h, Usc.cs; Maestro user's guide 0J40).
//
// Units (as the device counts them):
//  * target and position: quarter-microseconds of pulse width ("qus"); 6000 = 1500 us,
//    0 = pulses off.
//  * speed: qus per 10 ms tick; 0 = unlimited.
//  * acceleration: qus per 10 ms per 80 ms, 0..255; 0 = unlimited. Per 10 ms tick the speed
//    changes by acceleration / 8 qus per tick.
// The position is the commanded pulse, not feedback from the servo: the mount adds a
// mechanical settle time after the position reaches the target.

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace relcam::rig::maestro {

inline constexpr std::uint16_t kVendorId = 0x1ffb;

enum class Model { kMicro6, kMini12, kMini18, kMini24 };

struct ModelInfo {
  Model model;
  std::uint16_t product_id;
  int channels;
  std::string_view name;
};

inline constexpr std::array<ModelInfo, 4> kModels{{
    {Model::kMicro6, 0x0089, 6, "Micro Maestro 6"},
    {Model::kMini12, 0x008a, 12, "Mini Maestro 12"},
    {Model::kMini18, 0x008b, 18, "Mini Maestro 18"},
    {Model::kMini24, 0x008c, 24, "Mini Maestro 24"},
}};

[[nodiscard]] std::optional<ModelInfo> modelFromProductId(std::uint16_t pid);
[[nodiscard]] const ModelInfo& modelInfo(Model m);
/// "micro6", "mini12", "mini18", "mini24" (the rig-config spelling).
[[nodiscard]] std::optional<Model> modelFromName(std::string_view name);
[[nodiscard]] std::string_view modelConfigName(Model m);

// bmRequestType
inline constexpr std::uint8_t kVendorOut = 0x40;
inline constexpr std::uint8_t kVendorIn = 0xC0;

// bRequest
inline constexpr std::uint8_t kGetParameter = 0x81;      ///< IN, wIndex = parameter
inline constexpr std::uint8_t kSetParameter = 0x82;      ///< OUT, wValue, wIndex = bytes<<8 | p
inline constexpr std::uint8_t kGetVariables = 0x83;      ///< IN
inline constexpr std::uint8_t kSetServoVariable = 0x84;  ///< OUT, speed / accel (ch | 0x80)
inline constexpr std::uint8_t kSetTarget = 0x85;         ///< OUT, wValue = qus, wIndex = ch
inline constexpr std::uint8_t kClearErrors = 0x86;       ///< OUT
inline constexpr std::uint8_t kGetServoSettings = 0x87;  ///< IN, Mini only
inline constexpr std::uint8_t kReinitialize = 0x90;      ///< OUT
/// 0x84, 0x85 and 0x86 also restart the serial-timeout timer.

// EEPROM parameters (GET/SET_PARAMETER)
inline constexpr std::uint8_t kParamSerialTimeout = 6;  ///< 2 bytes, units of 10 ms, 0 = off
inline constexpr std::uint8_t kParamServo0Home = 30;    ///< 2 bytes; 9 bytes per servo

// GET_VARIABLES layout
inline constexpr std::size_t kMicroVariablesSize = 140;
inline constexpr std::size_t kMiniVariablesSize = 8;
inline constexpr std::size_t kErrorsOffset = 2;        ///< u16, both layouts
inline constexpr std::size_t kMicroServosOffset = 98;  ///< Micro: servo records follow
inline constexpr std::size_t kServoRecordSize = 7;     ///< position u16, target u16, speed u16,
                                                       ///< acceleration u8 (little-endian)

/// Error register bits (latched until CLEAR_ERRORS).
enum ErrorBit : std::uint16_t {
  kErrSerialSignal = 1u << 0,
  kErrSerialOverrun = 1u << 1,
  kErrSerialBufferFull = 1u << 2,
  kErrSerialCrc = 1u << 3,
  kErrSerialProtocol = 1u << 4,
  kErrSerialTimeout = 1u << 5,
  kErrScriptStack = 1u << 6,
  kErrScriptCallStack = 1u << 7,
  kErrScriptProgramCounter = 1u << 8,
};

/// "serial timeout, script stack" for the set bits (unknown bits as "bit N").
[[nodiscard]] std::string describeErrors(std::uint16_t errors);

struct ServoStatus {
  std::uint16_t position = 0;  ///< qus
  std::uint16_t target = 0;    ///< qus
  std::uint16_t speed = 0;
  std::uint8_t acceleration = 0;
  friend bool operator==(const ServoStatus&, const ServoStatus&) = default;
};

struct Variables {
  std::uint16_t errors = 0;
  std::vector<ServoStatus> servos;
};

/// Decodes one 7-byte servo record.
[[nodiscard]] ServoStatus decodeServo(std::span<const std::uint8_t, kServoRecordSize> b);
void encodeServo(const ServoStatus& s, std::span<std::uint8_t, kServoRecordSize> b);

/// The firmware's per-channel slewing state, advanced in 10 ms ticks. Internal resolution is
/// 1/8 qus so that an acceleration of a changes the speed by a/8 qus per tick exactly.
class Slew {
 public:
  static constexpr int kTickMs = 10;

  /// Position in qus (rounded).
  [[nodiscard]] std::uint16_t position() const;
  /// Sets the position directly (power-up, or the first target after pulses were off).
  void setPosition(std::uint16_t qus);
  /// One 10 ms tick toward `target` under `speed` and `acceleration` (device units).
  /// Target 0 turns pulses off (position 0). While the position is 0 (unknown, after power-up
  /// or pulses off) the first target is reached at once: the firmware cannot slew from an
  /// unknown shaft position.
  void tick(std::uint16_t target, std::uint16_t speed, std::uint8_t acceleration);
  /// Speed in 1/8 qus per tick, signed (positive = increasing pulse).
  [[nodiscard]] std::int64_t velocity8() const { return vel8_; }

 private:
  std::int64_t pos8_ = 0;
  std::int64_t vel8_ = 0;
};

/// Ticks needed to slew from `from` to `to` (qus) under the model, at most `max_ticks`.
[[nodiscard]] std::int64_t slewTicks(std::uint16_t from, std::uint16_t to, std::uint16_t speed,
                                     std::uint8_t acceleration, std::int64_t max_ticks = 1'000'000);

}  // namespace relcam::rig::maestro
