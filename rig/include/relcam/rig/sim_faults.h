#pragma once
// Device faults scheduled into the simulated rig from its configuration (camera.sim.faults,
// mount.sim.faults; docs/rig.md "Fault injection"), so that a whole job, not only a unit test,
// can meet an unplugged camera or a controller that stops answering. Each fault fires at the
// n-th capture request (camera) or move (mount, the approach move included) of the device
// object, counting from 1; an unplug at 0 has the device absent from the start (the job
// begins with the cable out). An unplugged device comes back `for_s` later on the rig's Clock, or
// never when `for_s` is absent. Faults are not part of the rig's identity (RigConfig::toJson):
// a capture set resumes with the fault removed from the config, as it would after the real
// device was plugged back in.

#include <optional>
#include <vector>

#include "relcam/rig/clock.h"

namespace relcam::rig {

struct SimFault {
  enum class Kind {
    kUnplug,   ///< cable out: ENODEV / kNoDevice until it comes back
    kStall,    ///< camera: the next `count` captures time out (ETIMEDOUT)
    kTimeout,  ///< mount: the next `count` USB transfers time out
  };
  Kind kind = Kind::kUnplug;
  int at = 1;     ///< fires at this capture request / move (1-based); 0: unplugged from the start
  int count = 1;  ///< stall, timeout: how many in a row
  std::optional<Clock::Duration> duration;  ///< unplug: back after this long; empty = never
  bool power_cycled = false;                ///< mount unplug: the controller's RAM resets
};

/// The faults that fire at event number `n`.
[[nodiscard]] inline std::vector<SimFault> faultsAt(const std::vector<SimFault>& faults, int n) {
  std::vector<SimFault> out;
  for (const SimFault& f : faults) {
    if (f.at == n) out.push_back(f);
  }
  return out;
}

}  // namespace relcam::rig
