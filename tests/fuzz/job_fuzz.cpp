// libFuzzer target for the job parser (relcam::daemon::parseJob, docs/jobs.md): the input bytes
// are a job file's text, parsed against an input root in a temporary directory with the default
// limits. A job is untrusted input, so besides the sanitizers' findings (ASan, UBSan) the target
// aborts on a broken contract:
//   - a rejected job's error names the file (as every parser error must, "file:line:column");
//   - an accepted job has a valid name, frames within the limits, a hash, canonical JSON that
//     parses back, and a valid view at its first and last frame.
//
// The root holds what the seeds name: pano.exr, panoramas/city.exr, panoramas/forest.exr (a few
// bytes each: the parser checks a panorama's size, it does not read it), copies of config/'s rig
// configurations and calibration/ (which capture and stitch jobs name), a sub/ directory and
// escape.exr -> /etc/passwd, a symlink out of the root that must be refused.
//
//   relcam_job_fuzz -dict=tests/fuzz/job.dict CORPUS_DIR [SEED_DIR...]   (scripts/test.sh)
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "relcam/daemon/job.h"

namespace fs = std::filesystem;
using relcam::daemon::JobLimits;
using relcam::daemon::Roots;

namespace {

constexpr const char* kFileName = "fuzz.yaml";

struct Fixture {
  fs::path dir;  ///< the temporary input root
  Roots roots;
  JobLimits limits;
};

Fixture* fixture = nullptr;

[[noreturn]] void broken(const char* what, std::string_view detail) {
  std::fprintf(stderr, "relcam_job_fuzz: %s: %.*s\n", what, int(detail.size()), detail.data());
  std::abort();
}

void writeSmallFile(const fs::path& p) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << "not an image";
}

void removeRoot() {
  if (fixture == nullptr) return;
  std::error_code ec;
  fs::remove_all(fixture->dir, ec);
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* /*argc*/, char*** /*argv*/) {
  static Fixture f;
  std::string templ = (fs::temp_directory_path() / "relcam-job-fuzz-XXXXXX").string();
  if (mkdtemp(templ.data()) == nullptr) broken("mkdtemp", templ);
  f.dir = templ;
  writeSmallFile(f.dir / "pano.exr");
  writeSmallFile(f.dir / "panoramas/city.exr");
  writeSmallFile(f.dir / "panoramas/forest.exr");
  fs::create_directories(f.dir / "sub");
  std::error_code ec;
  fs::create_symlink("/etc/passwd", f.dir / "escape.exr", ec);
  const fs::path config = RELCAM_FUZZ_CONFIG_DIR;
  for (const auto& e : fs::directory_iterator(config, ec)) {
    if (e.path().extension() == ".yaml" && e.path().filename().string().starts_with("rig")) {
      fs::copy_file(e.path(), f.dir / e.path().filename(), ec);
    }
  }
  fs::copy(config / "calibration", f.dir / "calibration", fs::copy_options::recursive, ec);
  Roots r;
  r.inputs = {f.dir};
  auto resolved = r.resolved();
  if (!resolved) broken("input root", resolved.error().message);
  f.roots = *resolved;
  fixture = &f;
  std::atexit(removeRoot);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto job = relcam::daemon::parseJob(text, kFileName, fixture->roots, fixture->limits);
  if (!job) {
    if (job.error().message.find(kFileName) == std::string::npos) {
      broken("error does not name the file", job.error().message);
    }
    return 0;
  }
  if (!relcam::daemon::validJobName(job->name)) broken("accepted an invalid name", job->name);
  if (job->frames < 1 || job->frames > fixture->limits.max_frames) {
    broken("frames outside the limits", std::to_string(job->frames));
  }
  if (relcam::daemon::jobHash(*job).empty()) broken("empty job hash", job->name);
  const std::string described = relcam::daemon::describeJob(*job);
  if (!nlohmann::json::accept(described)) broken("describeJob is not JSON", described);
  for (int k : {0, job->frames - 1}) {
    auto frame = job->frameAt(k);
    if (!frame) broken("accepted job has an invalid frame", frame.error().message);
  }
  return 0;
}
