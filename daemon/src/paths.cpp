#include "relcam/daemon/paths.h"

#include <fmt/format.h>

#include <system_error>

namespace relcam::daemon {

namespace fs = std::filesystem;

Expected<Roots> Roots::resolved() const {
  Roots r;
  auto one = [](const fs::path& p, const char* what) -> Expected<fs::path> {
    std::error_code ec;
    fs::path c = fs::canonical(p, ec);
    if (ec) {
      return fail(ErrorCode::kIo, fmt::format("{} root {}", what, p.string()), ec.value());
    }
    if (!fs::is_directory(c, ec)) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("{} root {} is not a directory", what, p.string()));
    }
    return c;
  };
  for (const fs::path& p : inputs) {
    auto c = one(p, "input");
    if (!c) return std::unexpected(c.error());
    r.inputs.push_back(std::move(*c));
  }
  if (!output.empty()) {
    auto c = one(output, "output");
    if (!c) return std::unexpected(c.error());
    r.output = std::move(*c);
  }
  return r;
}

bool isWithin(const fs::path& p, const fs::path& root) {
  auto pi = p.begin();
  for (auto ri = root.begin(); ri != root.end(); ++ri, ++pi) {
    if (ri->empty() && std::next(ri) == root.end()) break;  // trailing slash
    if (pi == p.end() || *pi != *ri) return false;
  }
  return true;
}

Expected<fs::path> confineInput(std::string_view text, const Roots& roots, InputKind kind) {
  if (text.empty()) return fail(ErrorCode::kInvalidArgument, "empty path");
  const fs::path p{std::string(text)};
  for (const fs::path& part : p) {
    if (part == "..") {
      return fail(
          ErrorCode::kInvalidArgument,
          fmt::format("path '{}' has a '..' component (paths stay inside the roots)", text));
    }
  }
  if (roots.inputs.empty()) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("path '{}': no input roots are configured", text));
  }
  std::string tried;
  for (const fs::path& root : roots.inputs) {
    fs::path candidate = p.is_absolute() ? p.lexically_normal() : (root / p).lexically_normal();
    if (!isWithin(candidate, root)) continue;
    std::error_code ec;
    if (!fs::exists(fs::symlink_status(candidate, ec))) {
      tried += fmt::format("{}{}", tried.empty() ? "" : ", ", candidate.string());
      continue;
    }
    fs::path resolved = fs::canonical(candidate, ec);
    if (ec) {
      return fail(ErrorCode::kIo, fmt::format("path '{}'", text), ec.value());
    }
    if (!isWithin(resolved, root)) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("path '{}' resolves to {} outside its root {} (symlink)", text,
                              resolved.string(), root.string()));
    }
    if (kind == InputKind::kFile && !fs::is_regular_file(resolved, ec)) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("path '{}' is not a regular file", text));
    }
    if (kind == InputKind::kDirectory && !fs::is_directory(resolved, ec)) {
      return fail(ErrorCode::kInvalidArgument, fmt::format("path '{}' is not a directory", text));
    }
    return resolved;
  }
  if (p.is_absolute() && tried.empty()) {
    std::string list;
    for (const fs::path& r : roots.inputs) list += (list.empty() ? "" : ", ") + r.string();
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("path '{}' is outside the input roots ({})", text, list));
  }
  return fail(ErrorCode::kIo, fmt::format("path '{}' not found (tried {})", text, tried), ENOENT);
}

}  // namespace relcam::daemon
