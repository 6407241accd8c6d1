#include "relcam/rig/maestro_protocol.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstdlib>

namespace relcam::rig::maestro {

std::optional<ModelInfo> modelFromProductId(std::uint16_t pid) {
  for (const auto& m : kModels) {
    if (m.product_id == pid) return m;
  }
  return std::nullopt;
}

const ModelInfo& modelInfo(Model m) {
  for (const auto& info : kModels) {
    if (info.model == m) return info;
  }
  return kModels[0];
}

std::optional<Model> modelFromName(std::string_view name) {
  if (name == "micro6") return Model::kMicro6;
  if (name == "mini12") return Model::kMini12;
  if (name == "mini18") return Model::kMini18;
  if (name == "mini24") return Model::kMini24;
  return std::nullopt;
}

std::string_view modelConfigName(Model m) {
  switch (m) {
    case Model::kMicro6: return "micro6";
    case Model::kMini12: return "mini12";
    case Model::kMini18: return "mini18";
    case Model::kMini24: return "mini24";
  }
  return "micro6";
}

std::string describeErrors(std::uint16_t errors) {
  static constexpr std::array<std::string_view, 9> kNames{
      "serial signal error", "serial overrun",          "serial RX buffer full",
      "serial CRC error",    "serial protocol error",   "serial timeout",
      "script stack error",  "script call stack error", "script program counter error"};
  std::string out;
  for (int bit = 0; bit < 16; ++bit) {
    if ((errors & (1u << bit)) == 0) continue;
    if (!out.empty()) out += ", ";
    if (bit < static_cast<int>(kNames.size())) {
      out += kNames[static_cast<std::size_t>(bit)];
    } else {
      out += fmt::format("bit {}", bit);
    }
  }
  return out.empty() ? std::string("none") : out;
}

ServoStatus decodeServo(std::span<const std::uint8_t, kServoRecordSize> b) {
  auto u16 = [&](std::size_t i) {
    return static_cast<std::uint16_t>(b[i] | (static_cast<unsigned>(b[i + 1]) << 8));
  };
  return ServoStatus{u16(0), u16(2), u16(4), b[6]};
}

void encodeServo(const ServoStatus& s, std::span<std::uint8_t, kServoRecordSize> b) {
  auto put = [&](std::size_t i, std::uint16_t v) {
    b[i] = static_cast<std::uint8_t>(v & 0xff);
    b[i + 1] = static_cast<std::uint8_t>(v >> 8);
  };
  put(0, s.position);
  put(2, s.target);
  put(4, s.speed);
  b[6] = s.acceleration;
}

std::uint16_t Slew::position() const { return static_cast<std::uint16_t>((pos8_ + 4) / 8); }

void Slew::setPosition(std::uint16_t qus) {
  pos8_ = static_cast<std::int64_t>(qus) * 8;
  vel8_ = 0;
}

void Slew::tick(std::uint16_t target, std::uint16_t speed, std::uint8_t acceleration) {
  if (target == 0) {  // pulses off
    pos8_ = 0;
    vel8_ = 0;
    return;
  }
  if (pos8_ == 0) {  // unknown shaft position: jump
    setPosition(target);
    return;
  }
  const std::int64_t t8 = static_cast<std::int64_t>(target) * 8;
  const std::int64_t d = t8 - pos8_;
  if (d == 0) {
    vel8_ = 0;
    return;
  }
  const std::int64_t sign = d > 0 ? 1 : -1;
  const std::int64_t dist = std::abs(d);
  const std::int64_t vmax = speed == 0 ? dist : static_cast<std::int64_t>(speed) * 8;
  std::int64_t v;  // speed toward the target this tick, 1/8 qus per tick
  if (acceleration == 0) {
    v = vmax;
  } else {
    const std::int64_t a = acceleration;
    const std::int64_t toward = vel8_ * sign;  // negative: still moving away
    if (toward < 0) {
      v = toward + a;  // brake first
    } else if (toward * toward >= 2 * a * dist) {
      v = std::max(toward - a, a);  // decelerate, but keep creeping toward the target
    } else {
      v = std::min(toward + a, vmax);
    }
  }
  const std::int64_t step = std::min(v, dist);
  pos8_ += sign * step;
  vel8_ = (pos8_ == t8) ? 0 : sign * v;
}

std::int64_t slewTicks(std::uint16_t from, std::uint16_t to, std::uint16_t speed,
                       std::uint8_t acceleration, std::int64_t max_ticks) {
  Slew s;
  s.setPosition(from);
  std::int64_t n = 0;
  while (s.position() != to || s.velocity8() != 0) {
    if (n >= max_ticks) return max_ticks;
    s.tick(to, speed, acceleration);
    ++n;
  }
  return n;
}

}  // namespace relcam::rig::maestro
