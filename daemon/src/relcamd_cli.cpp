#include <fmt/format.h>
#include <fmt/ostream.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>

#include "relcam/daemon/config.h"
#include "relcam/daemon/relcamd.h"
#include "relcam/daemon/service.h"

namespace relcam::daemon {

int relcamdMain(int argc, const char* const* argv) {
  CLI::App app{
      "relcamd: the relcam service. Takes job files from the spool under its state directory "
      "(submit them with `relcam submit`), runs them by priority with checkpoints (one capture "
      "at a time on the rig, a render beside it), and resumes interrupted jobs at start. Runs in "
      "the foreground as a systemd Type=notify service (config/relcamd.service); SIGHUP re-reads "
      "the configuration, SIGTERM stops after the current frame, shot or stitch step (the rig "
      "parked) and exits 0."};
  std::string config, state_dir, output_root, worker;
  std::vector<std::string> input_roots;
  bool exit_when_idle = false, check = false;
  app.add_option("--config", config,
                 "relcamd.yaml (default /etc/relcam/relcamd.yaml if present, else built-in "
                 "defaults)");
  app.add_option("--state-dir", state_dir, "override state_dir");
  app.add_option("--input-root", input_roots, "add an input root");
  app.add_option("--output-root", output_root, "override output_root");
  app.add_flag("--exit-when-idle", exit_when_idle,
               "exit 0 once the queue is empty (batch use) instead of waiting for jobs");
  app.add_option("--worker", worker,
                 "the relcam-worker executable (default: beside relcamd, else "
                 "the installed libexec/relcam/relcam-worker)");
  app.add_flag("--check-config", check, "validate the configuration, print it and exit");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  ServiceOptions so;
  for (const char* installed : {RELCAM_CONFIG_INSTALLED, "/etc/relcam/relcamd.yaml"}) {
    if (config.empty() && std::filesystem::exists(installed)) config = installed;
  }
  if (!config.empty()) {
    auto c = loadDaemonConfig(config);
    if (!c) {
      fmt::print(stderr, "<3>relcamd: {}\n", c.error().describe());
      return 2;
    }
    so.config = std::move(*c);
    so.config_path = config;
  } else {
    so.config = DaemonConfig::defaults();
  }
  if (!state_dir.empty()) {
    so.config.state_dir = state_dir;
    if (config.empty()) {
      so.config.cache_dir = so.config.state_dir / "cache";
      so.config.roots.output = so.config.state_dir / "output";
    }
  }
  if (!output_root.empty()) so.config.roots.output = output_root;
  for (const auto& r : input_roots) so.config.roots.inputs.emplace_back(r);
  so.exit_when_idle = exit_when_idle;
  if (worker.empty()) {
    std::error_code ec;
    const auto self = std::filesystem::read_symlink("/proc/self/exe", ec);
    // Beside relcamd (a build tree), in the prefix it was installed to, or where it was built for.
    worker = RELCAM_WORKER_INSTALLED;
    for (const auto& candidate :
         {self.parent_path() / "relcam-worker",
          self.parent_path().parent_path() / "libexec/relcam/relcam-worker"}) {
      if (!ec && std::filesystem::exists(candidate)) {
        worker = candidate.string();
        break;
      }
    }
  }
  so.worker = worker;
  if (check) {
    DaemonConfig c = so.config;
    auto roots = c.roots.resolved();
    fmt::print("config: {}\nstate_dir: {}\ncache_dir: {}\noutput_root: {}\n", c.source,
               c.state_dir.string(), c.cache_dir.string(), c.roots.output.string());
    if (c.cache_max_bytes == 0) {
      fmt::print("cache_max_mb: 0 (no limit)\n");
    } else {
      fmt::print("cache_max_mb: {}\n", c.cache_max_bytes >> 20);
    }
    for (const auto& r : c.roots.inputs) fmt::print("input_root: {}\n", r.string());
    fmt::print("limits: {}x{} px, {} frames, {:.3g} samples per job\nthreads: {}\n",
               c.limits.max_width, c.limits.max_height, c.limits.max_frames,
               c.limits.max_total_samples, c.threads);
    if (!roots) {
      fmt::print(stderr, "relcamd: {}\n", roots.error().describe());
      return 1;
    }
    return 0;
  }
  return runService(so);
}

}  // namespace relcam::daemon
