// The strict YAML reader: what it accepts, what hostile input it refuses, and that every error
// names file:line:column.

#include "relcam/common/yaml.h"

#include <gtest/gtest.h>

#include <string>

namespace relcam::yaml {
namespace {

Expected<Node> parse(std::string_view text, const Limits& limits = {}) {
  return parseString(text, "test.yaml", limits);
}

void expectError(std::string_view text, std::string_view where, std::string_view what,
                 const Limits& limits = {}) {
  auto r = parse(text, limits);
  ASSERT_FALSE(r) << text;
  EXPECT_EQ(r.error().code, ErrorCode::kParse) << r.error().message;
  EXPECT_NE(r.error().message.find(where), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find(what), std::string::npos) << r.error().message;
}

TEST(Yaml, ReadsMappingsSequencesAndScalarsWithMarks) {
  auto r = parse("a: 1\nb:\n  - x\n  - 'y'\nc: {d: true}\n");
  ASSERT_TRUE(r) << r.error().message;
  ASSERT_TRUE(r->isMapping());
  EXPECT_EQ(r->keys(), (std::vector<std::string>{"a", "b", "c"}));
  const Node* b = r->find("b");
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(b->isSequence());
  EXPECT_EQ(b->children()[1].scalar(), "y");
  EXPECT_FALSE(b->children()[1].plain());
  EXPECT_EQ(b->children()[1].mark().line, 4);
  EXPECT_EQ(b->children()[1].mark().column, 5);
  EXPECT_EQ(b->children()[1].where(), "test.yaml:4:5");
  EXPECT_EQ(*asBool(*r->find("c")->find("d")), true);
  EXPECT_EQ(r->keyMarks()[2].line, 5);
}

TEST(Yaml, RefusesHostileInput) {
  expectError("a: &x 1\nb: *x\n", "test.yaml:1:4", "anchors");
  expectError("a: [1]\nb: *x\n", "test.yaml:2:4", "alias");
  expectError("a: 1\na: 2\n", "test.yaml:2:1", "duplicate key 'a'");
  expectError("a: 1\n---\nb: 2\n", "test.yaml:2:1", "only one YAML document");
  expectError("a: !!str 1\n", "test.yaml:1:4", "tags");
  expectError("? [1, 2]\n: 3\n", "test.yaml:1:3", "keys must be scalars");
  expectError("a: \"x\\0y\"\n", "test.yaml:1:4", "control character 0x00");
  expectError("a: \"\\x07\"\n", "test.yaml:1:4", "control character 0x07");
  expectError(std::string("a: \xff\xfe\n"), "test.yaml:", "UTF-8");
  expectError("a: [1, 2\n", "test.yaml:", "");
  expectError("", "test.yaml:", "empty");
  std::string deep;
  for (int i = 0; i < 40; ++i) deep += "[";
  expectError(deep, "test.yaml:1:", "nesting deeper than 32");
  std::string many = "[";
  for (int i = 0; i < 200; ++i) many += "1,";
  many += "1]";
  Limits small;
  small.max_nodes = 100;
  expectError(many, "test.yaml:1:", "more than 100 nodes", small);
  small = {};
  small.max_scalar_bytes = 8;
  expectError("a: 123456789\n", "test.yaml:1:4", "exceeds the limit", small);
  small = {};
  small.max_bytes = 4;
  auto big = parse("a: 12345\n", small);
  ASSERT_FALSE(big);
  EXPECT_NE(big.error().message.find("more than the limit"), std::string::npos);
}

TEST(Yaml, StrictConversions) {
  auto r = parse("d: 1.5e3\ni: -42\nneg: +7\nb: yes\nhex: 0x10\nnan: .nan\ns: '12'\nbig: 1e999\n");
  ASSERT_TRUE(r);
  EXPECT_EQ(*asDouble(*r->find("d")), 1500.0);
  EXPECT_EQ(*asInteger(*r->find("i"), -100, 100), -42);
  EXPECT_EQ(*asInteger(*r->find("neg"), 0, 10), 7);
  EXPECT_FALSE(asInteger(*r->find("i"), 0, 100));
  EXPECT_FALSE(asBool(*r->find("b")));  // only true/false
  EXPECT_FALSE(asInteger(*r->find("hex"), 0, 100));
  EXPECT_FALSE(asDouble(*r->find("nan")));
  EXPECT_FALSE(asDouble(*r->find("big")));
  EXPECT_EQ(*asString(*r->find("s")), "12");
  auto e = asDouble(*r->find("b"));
  ASSERT_FALSE(e);
  EXPECT_NE(e.error().message.find("test.yaml:4:4"), std::string::npos);
}

TEST(Yaml, MapReaderReportsUnknownAndMissingKeys) {
  auto r = parse("speed: 3\nsped: 4\nname: x\n");
  ASSERT_TRUE(r);
  auto m = MapReader::of(*r, "axis");
  ASSERT_TRUE(m);
  EXPECT_EQ(*m->optional<double>("speed", 0.0), 3.0);
  EXPECT_EQ(*m->required<std::string>("name"), "x");
  EXPECT_EQ(*m->optional<int>("channel", 5), 5);
  auto missing = m->required<double>("limit");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("test.yaml:1:1: axis: missing key 'limit'"),
            std::string::npos);
  auto done = m->finish();
  ASSERT_FALSE(done);
  EXPECT_NE(done.error().message.find("test.yaml:2:1: unknown key 'sped' in axis"),
            std::string::npos)
      << done.error().message;
  EXPECT_NE(done.error().message.find("speed"), std::string::npos);
  auto seq = parse("[1]");
  ASSERT_TRUE(seq);
  EXPECT_FALSE(MapReader::of(*seq, "root"));
  // Null values count as absent.
  auto n = parse("a: ~\nb:\n");
  ASSERT_TRUE(n);
  auto mn = MapReader::of(*n, "x");
  EXPECT_EQ(*mn->optional<double>("a", 2.0), 2.0);
  EXPECT_FALSE(mn->required("b"));
}

}  // namespace
}  // namespace relcam::yaml
