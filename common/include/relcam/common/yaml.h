#pragma once
// A strict YAML reader for relcam's configuration and job files, on libyaml's event API.
//
// Accepted: one document of block or flow mappings, sequences and scalars, UTF-8.
// Refused, with file:line:column: more than one document, anchors and aliases (so no alias
// bombs or cycles), explicit tags, non-scalar or duplicate mapping keys, NUL and control bytes
// in scalars (escaped ones included), nesting deeper than Limits::max_depth, more than
// Limits::max_nodes nodes, scalars longer than Limits::max_scalar_bytes, and files larger
// than Limits::max_bytes (checked before parsing). libyaml itself rejects invalid UTF-8 and raw
// control characters. Scalars keep their text; typed conversions are strict (a whole-string
// number, `true`/`false` only) and MapReader reports unknown keys as errors.
// (design.md records why yaml-cpp 0.7 is not used for untrusted input.)

#include <cstddef>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "relcam/common/error.h"

namespace relcam::yaml {

struct Limits {
  std::size_t max_bytes = 1u << 20;
  int max_depth = 32;
  std::size_t max_nodes = 100000;
  std::size_t max_scalar_bytes = 64u << 10;
};

/// 1-based position in the source.
struct Mark {
  int line = 0;
  int column = 0;
};

class Node {
 public:
  enum class Kind { kScalar, kSequence, kMapping };

  [[nodiscard]] Kind kind() const { return kind_; }
  [[nodiscard]] bool isScalar() const { return kind_ == Kind::kScalar; }
  [[nodiscard]] bool isSequence() const { return kind_ == Kind::kSequence; }
  [[nodiscard]] bool isMapping() const { return kind_ == Kind::kMapping; }
  [[nodiscard]] Mark mark() const { return mark_; }
  [[nodiscard]] const std::string& file() const;
  /// "file:line:column".
  [[nodiscard]] std::string where() const;
  /// A kParse error prefixed with where().
  [[nodiscard]] Error error(std::string_view message) const;

  /// Scalar text (empty for collections).
  [[nodiscard]] const std::string& scalar() const { return scalar_; }
  /// True for an unquoted scalar (only a plain scalar can mean null).
  [[nodiscard]] bool plain() const { return plain_; }
  /// Plain "", "~", "null", "Null" or "NULL".
  [[nodiscard]] bool isNull() const;

  /// Sequence items, or mapping values in document order.
  [[nodiscard]] const std::vector<Node>& children() const { return children_; }
  /// Mapping keys, parallel to children().
  [[nodiscard]] const std::vector<std::string>& keys() const { return keys_; }
  [[nodiscard]] const std::vector<Mark>& keyMarks() const { return key_marks_; }
  /// Mapping lookup; nullptr when absent or not a mapping.
  [[nodiscard]] const Node* find(std::string_view key) const;

 private:
  friend class Builder;
  Kind kind_ = Kind::kScalar;
  Mark mark_;
  std::shared_ptr<const std::string> file_;
  std::string scalar_;
  bool plain_ = true;
  std::vector<Node> children_;
  std::vector<std::string> keys_;
  std::vector<Mark> key_marks_;
};

/// Parses `text`; `file_name` names it in messages.
[[nodiscard]] Expected<Node> parseString(std::string_view text, std::string file_name,
                                         const Limits& limits = {});
/// Reads (size-capped) and parses a file.
[[nodiscard]] Expected<Node> parseFile(const std::filesystem::path& path,
                                       const Limits& limits = {});

// Strict conversions of a scalar node.
[[nodiscard]] Expected<std::string> asString(const Node& n);
/// A finite number, the whole scalar (decimal or exponent form; no hex, inf or nan).
[[nodiscard]] Expected<double> asDouble(const Node& n);
[[nodiscard]] Expected<long long> asInteger(const Node& n, long long min, long long max);
/// `true` or `false`.
[[nodiscard]] Expected<bool> asBool(const Node& n);

/// Reads one mapping strictly: every key must be asked for, unknown keys are errors.
///   yaml::MapReader m(node, "mount");          // or MapReader::of() to check the kind
///   auto speed = m.optional<double>("max_speed_deg_s", 0.0);
///   auto axes = m.required("axes");           // const Node*
///   if (auto done = m.finish(); !done) ...
class MapReader {
 public:
  /// Fails unless `node` is a mapping.
  static Expected<MapReader> of(const Node& node, std::string_view what);

  /// The value node for `key`, or an error naming the mapping's position.
  Expected<const Node*> required(std::string_view key);
  /// The value node or nullptr.
  const Node* optional(std::string_view key);

  template <class T>
  Expected<T> required(std::string_view key);
  template <class T>
  Expected<T> optional(std::string_view key, T fallback);
  /// Integer within [min, max].
  Expected<long long> requiredInteger(std::string_view key, long long min, long long max);
  Expected<long long> optionalInteger(std::string_view key, long long fallback, long long min,
                                      long long max);

  /// Errors at the first key nobody asked for, listing the known ones.
  Expected<void> finish() const;
  [[nodiscard]] const Node& node() const { return *node_; }

 private:
  MapReader(const Node& node, std::string what) : node_(&node), what_(std::move(what)) {}
  template <class T>
  static Expected<T> convert(const Node& n);

  const Node* node_;
  std::string what_;
  std::set<std::string, std::less<>> asked_;
};

template <class T>
Expected<T> MapReader::convert(const Node& n) {
  if constexpr (std::is_same_v<T, double>) {
    return asDouble(n);
  } else if constexpr (std::is_same_v<T, bool>) {
    return asBool(n);
  } else if constexpr (std::is_same_v<T, std::string>) {
    return asString(n);
  } else {
    static_assert(std::is_integral_v<T>, "MapReader reads double, bool, std::string, integers");
    auto v = asInteger(n, static_cast<long long>(std::numeric_limits<T>::min()),
                       static_cast<long long>(std::numeric_limits<T>::max()));
    if (!v) return std::unexpected(v.error());
    return static_cast<T>(*v);
  }
}

template <class T>
Expected<T> MapReader::required(std::string_view key) {
  auto n = required(key);
  if (!n) return std::unexpected(n.error());
  return convert<T>(**n);
}

template <class T>
Expected<T> MapReader::optional(std::string_view key, T fallback) {
  const Node* n = optional(key);
  if (n == nullptr) return fallback;
  return convert<T>(*n);
}

}  // namespace relcam::yaml
