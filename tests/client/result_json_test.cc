// Tests of the JSON writer and of result.json (result-schema.md).
#include "result_json.h"

#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "client/json_value.h"
#include "json_writer.h"
#include "testing/status_matchers.h"

namespace blendseg::client {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::JsonValue;
using ::blendseg::testing::ParseJson;
using ::blendseg::testing::ParseJsonFile;
using ::blendseg::testing::StatusIs;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

uint64_t Bits(double d) {
  uint64_t u = 0;
  std::memcpy(&u, &d, sizeof(u));
  return u;
}

TEST(JsonWriterTest, DoublesRoundTripBitExactly) {
  const double values[] = {0.1,
                           0.1 + 0.2,
                           1.0 / 3.0,
                           -2.5e-7,
                           6.02214076e23,
                           std::numeric_limits<double>::min(),
                           std::numeric_limits<double>::denorm_min(),
                           std::numeric_limits<double>::max(),
                           -0.0,
                           123456789.12345678,
                           1e21,
                           3.0};
  for (const double v : values) {
    SCOPED_TRACE(v);
    const std::string text = FormatJsonDouble(v);
    ASSERT_THAT(ParseJson(text), IsOk()) << text;
    EXPECT_EQ(Bits(std::strtod(text.c_str(), nullptr)), Bits(v)) << text;
  }
  // Shortest form, not 17 digits.
  EXPECT_EQ(FormatJsonDouble(0.1), "0.1");
  EXPECT_EQ(FormatJsonDouble(3.0), "3");
}

TEST(JsonWriterTest, NonFiniteNumbersAreWrittenAsNull) {
  std::ostringstream out;
  JsonWriter w(out);
  w.BeginArray();
  w.Double(std::numeric_limits<double>::quiet_NaN());
  w.Double(std::numeric_limits<double>::infinity());
  w.Double(-std::numeric_limits<double>::infinity());
  w.Double(1.5);
  w.EndArray();
  ASSERT_TRUE(w.Finish());
  EXPECT_EQ(out.str(), "[null, null, null, 1.5]\n");
}

TEST(JsonWriterTest, StringsAreEscaped) {
  std::ostringstream out;
  JsonWriter w(out);
  w.BeginObject();
  w.Key("k\"ey");
  w.String("a\\b\n\t\x01" "end");
  w.EndObject();
  ASSERT_TRUE(w.Finish());
  EXPECT_EQ(out.str(), "{\"k\\\"ey\": \"a\\\\b\\n\\t\\u0001end\"}\n");
  absl::StatusOr<JsonValue> parsed = ParseJson(out.str());
  ASSERT_THAT(parsed, IsOk());
  EXPECT_EQ((*parsed)["k\"ey"].string, "a\\b\n\t\x01" "end");
}

TEST(JsonWriterTest, MultilineContainersIndentAndCompactOnesDoNot) {
  std::ostringstream out;
  JsonWriter w(out);
  w.BeginObject(/*multiline=*/true);
  w.Key("a");
  w.BeginArray();
  w.Int(1);
  w.Int(-2);
  w.EndArray();
  w.Key("b");
  w.BeginArray(/*multiline=*/true);
  w.Uint(3);
  w.EndArray();
  w.Key("e");
  w.BeginObject(/*multiline=*/true);
  w.EndObject();
  w.EndObject();
  ASSERT_TRUE(w.Finish());
  EXPECT_EQ(out.str(), "{\n  \"a\": [1, -2],\n  \"b\": [\n    3\n  ],\n  \"e\": {}\n}\n");
}

TEST(JsonWriterTest, MisuseIsReportedNotWritten) {
  {
    std::ostringstream out;
    JsonWriter w(out);
    w.BeginObject();
    w.Int(1);  // a value without a key
    w.EndObject();
    EXPECT_FALSE(w.Finish());
    EXPECT_TRUE(w.misused());
  }
  {
    std::ostringstream out;
    JsonWriter w(out);
    w.BeginArray();
    EXPECT_FALSE(w.Finish());  // unclosed array
  }
  {
    std::ostringstream out;
    JsonWriter w(out);
    w.EndObject();  // nothing open
    EXPECT_FALSE(w.ok());
  }
}

v1::Vec3 V(double x, double y, double z) {
  v1::Vec3 v;
  v.set_x(x);
  v.set_y(y);
  v.set_z(z);
  return v;
}

// A reply with one patch of every class, timings, a repair and statistics.
SegmentReply MakeReply() {
  SegmentReply r;
  r.face_patch = {6, 0, 1, 2, 3, 4, 5, 0, 6, 6};
  auto add = [&r](uint32_t id, v1::PatchClass cls) -> v1::Patch& {
    v1::Patch p;
    p.set_id(id);
    p.set_patch_class(cls);
    p.set_area(0.1 + 0.2 * id);
    p.set_face_count(id + 1);
    p.set_rms_error(1.0 / 3.0);
    p.set_max_error(1e-300);
    r.patches.push_back(p);
    return r.patches.back();
  };
  {
    v1::Patch& p = add(0, v1::PATCH_CLASS_PLANE);
    *p.mutable_plane()->mutable_point() = V(0.1, 0.2, 0.3);
    *p.mutable_plane()->mutable_normal() = V(0, 0, 1);
  }
  {
    v1::Patch& p = add(1, v1::PATCH_CLASS_CYLINDER);
    *p.mutable_cylinder()->mutable_axis_point() = V(1, 2, 3);
    *p.mutable_cylinder()->mutable_axis_dir() = V(0, 1, 0);
    p.mutable_cylinder()->set_radius(6.000000000000001);
  }
  {
    v1::Patch& p = add(2, v1::PATCH_CLASS_CONE);
    *p.mutable_cone()->mutable_apex() = V(0, 0, -5);
    *p.mutable_cone()->mutable_axis_dir() = V(0, 0, 1);
    p.mutable_cone()->set_half_angle(0.5235987755982988);
  }
  {
    v1::Patch& p = add(3, v1::PATCH_CLASS_SPHERE);
    *p.mutable_sphere()->mutable_center() = V(1, 1, 1);
    p.mutable_sphere()->set_radius(2.5);
  }
  {
    v1::Patch& p = add(4, v1::PATCH_CLASS_TORUS);
    *p.mutable_torus()->mutable_center() = V(0, 0, 0);
    *p.mutable_torus()->mutable_axis_dir() = V(0, 0, 1);
    p.mutable_torus()->set_major_radius(20);
    p.mutable_torus()->set_minor_radius(std::numeric_limits<double>::quiet_NaN());
  }
  {
    v1::Patch& p = add(5, v1::PATCH_CLASS_FREEFORM);
    p.mutable_freeform();
  }
  {
    v1::Patch& p = add(6, v1::PATCH_CLASS_BLEND);
    v1::BlendParams* b = p.mutable_blend();
    b->set_radius(6.0);
    v1::RadiusSample* s0 = b->add_radius_profile();
    s0->set_t(0);
    s0->set_radius(5.5);
    v1::RadiusSample* s1 = b->add_radius_profile();
    s1->set_t(1);
    s1->set_radius(6.5);
    *b->mutable_trajectory()->add_points() = V(0, 0, 0);
    *b->mutable_trajectory()->add_points() = V(1, 0, 0);
    b->mutable_trajectory()->mutable_bspline()->set_degree(1);
    for (const double k : {0.0, 0.0, 1.0, 1.0}) b->mutable_trajectory()->mutable_bspline()->add_knots(k);
    *b->mutable_trajectory()->mutable_bspline()->add_control_points() = V(0, 0, 0);
    *b->mutable_trajectory()->mutable_bspline()->add_control_points() = V(1, 0, 0);
    b->add_supports(0);
    b->add_supports(1);
    for (int i = 0; i < 2; ++i) {
      v1::BlendSection* section = b->add_sections();
      section->set_radius(5.0 + i);
      *section->mutable_trajectory()->add_points() = V(i, 0, 0);
      *section->mutable_trajectory()->add_points() = V(i, 1, 0);
    }
    v1::BlendConvergence* c = b->mutable_convergence();
    c->set_start(v1::BLEND_FIT_START_OFFSET);
    c->set_iterations(7);
    c->set_energy(0.25);
    c->set_rms_residual(0.5);
    c->set_converged(true);
  }
  v1::SegmentSummary& s = r.summary;
  s.set_face_count(r.face_patch.size());
  s.set_vertex_count(12);
  s.set_patch_count(r.patches.size());
  const std::pair<v1::Stage, double> timings[] = {
      {v1::STAGE_DECODE, 1.25},           {v1::STAGE_REPAIR, 2},
      {v1::STAGE_CURVATURE, 3},           {v1::STAGE_INITIAL_LABELLING, 4},
      {v1::STAGE_SUPERFACETS, 5},         {v1::STAGE_SUPERFACET_LABELLING, 6},
      {v1::STAGE_PATCHES, 7},             {v1::STAGE_FITTING, 8},
      {v1::STAGE_BLEND_FITTING, 9}};
  for (const auto& [stage, ms] : timings) {
    v1::StageTiming* t = s.add_timings();
    t->set_stage(stage);
    t->set_ms(ms);
  }
  v1::MeshRepair* repair = s.add_repairs();
  repair->set_kind(v1::REPAIR_KIND_WELDED_VERTICES);
  repair->set_count(3);
  repair->set_detail("welded 3 vertices");
  repair->add_examples(7);
  s.mutable_statistics()->set_input_faces(10);
  s.mutable_statistics()->set_input_vertices(12);
  s.mutable_statistics()->set_working_faces(10);
  s.mutable_statistics()->set_patches(7);
  return r;
}

ResultJsonContext MakeContext() {
  ResultJsonContext c;
  c.input_path = "parts/a \"b\".ply";
  c.faces = 10;
  c.vertices = 12;
  c.total_ms = 812.5;
  c.client_timings_ms = {{"read", 1.5}, {"encode", 2.5}, {"request", 800}};
  return c;
}

absl::StatusOr<JsonValue> WriteAndParse(const SegmentReply& reply, const ResultJsonContext& c) {
  std::ostringstream out;
  const absl::Status s = WriteResultJson(out, reply, c);
  if (!s.ok()) return s;
  return ParseJson(out.str());
}

std::vector<std::string> Keys(const JsonValue& v) { return v.key_order; }

TEST(ResultJsonTest, HasEverySchemaKey) {
  absl::StatusOr<JsonValue> doc = WriteAndParse(MakeReply(), MakeContext());
  ASSERT_THAT(doc, IsOk());
  const JsonValue& d = *doc;
  for (const char* key : {"mesh", "face_patch", "patches", "timings_ms", "repairs", "statistics"}) {
    EXPECT_TRUE(d.Has(key)) << key;
  }
  EXPECT_EQ(d["input"].string, "parts/a \"b\".ply");
  EXPECT_EQ(d["mesh"]["faces"].number, 10);
  EXPECT_EQ(d["mesh"]["vertices"].number, 12);
  ASSERT_EQ(d["patches"].array.size(), 7u);

  // params keys by class, exactly as result-schema.md names them.
  const std::map<std::string, std::vector<std::string>> params_keys = {
      {"plane", {"point", "normal"}},
      {"cylinder", {"axis_point", "axis_dir", "radius"}},
      {"cone", {"apex", "axis_dir", "half_angle"}},
      {"sphere", {"center", "radius"}},
      {"torus", {"center", "axis_dir", "major_radius", "minor_radius"}},
      {"freeform", {}}};
  std::set<std::string> classes;
  for (const JsonValue& p : d["patches"].array) {
    const std::string cls = p["class"].string;
    SCOPED_TRACE(cls);
    classes.insert(cls);
    for (const char* key : {"id", "class", "area", "faces", "rms_error"}) {
      EXPECT_TRUE(p.Has(key)) << key;
    }
    if (cls == "blend") {
      EXPECT_FALSE(p.Has("params"));
      const JsonValue& b = p["blend"];
      EXPECT_EQ(b["radius"].number, 6.0);
      ASSERT_EQ(b["radius_profile"].array.size(), 2u);
      EXPECT_EQ(b["radius_profile"][1][0].number, 1.0);
      EXPECT_EQ(b["radius_profile"][1][1].number, 6.5);
      ASSERT_EQ(b["trajectory"]["points"].array.size(), 2u);
      EXPECT_EQ(b["trajectory"]["points"][1][0].number, 1.0);
      EXPECT_EQ(b["trajectory"]["closed"].type, JsonValue::Type::kBool);
      EXPECT_EQ(b["trajectory"]["bspline"]["degree"].number, 1);
      EXPECT_EQ(b["trajectory"]["bspline"]["knots"].array.size(), 4u);
      EXPECT_EQ(b["trajectory"]["bspline"]["control_points"].array.size(), 2u);
      ASSERT_EQ(b["supports"].array.size(), 2u);
      EXPECT_EQ(b["supports"][1].number, 1);
      ASSERT_EQ(b["sections"].array.size(), 2u);
      EXPECT_EQ(b["sections"][1]["radius"].number, 6.0);
      EXPECT_EQ(b["sections"][1]["trajectory"]["points"].array.size(), 2u);
      EXPECT_EQ(b["convergence"]["start"].string, "offset");
      EXPECT_EQ(b["convergence"]["iterations"].number, 7);
      EXPECT_EQ(b["convergence"]["energy"].number, 0.25);
      EXPECT_EQ(b["convergence"]["rms_residual"].number, 0.5);
      EXPECT_EQ(b["convergence"]["converged"].type, JsonValue::Type::kBool);
      continue;
    }
    ASSERT_TRUE(params_keys.count(cls)) << "unexpected class";
    EXPECT_EQ(Keys(p["params"]), params_keys.at(cls));
    for (const std::string& key : params_keys.at(cls)) {
      const JsonValue& v = p["params"][key];
      if (v.is_array()) {
        EXPECT_EQ(v.array.size(), 3u) << key;
      }
    }
  }
  EXPECT_EQ(classes, (std::set<std::string>{"plane", "cylinder", "cone", "sphere", "torus",
                                            "blend", "freeform"}));

  EXPECT_EQ(Keys(d["timings_ms"]),
            (std::vector<std::string>{"total", "decode", "repair", "curvature",
                                      "initial_labelling", "superfacets", "superfacet_labelling",
                                      "patches", "fitting", "blend_fitting"}));
  EXPECT_EQ(d["timings_ms"]["total"].number, 812.5);
  EXPECT_EQ(d["timings_ms"]["decode"].number, 1.25);
  EXPECT_EQ(Keys(d["client_timings_ms"]), (std::vector<std::string>{"read", "encode", "request"}));
  ASSERT_EQ(d["repairs"].array.size(), 1u);
  EXPECT_EQ(d["repairs"][0]["kind"].string, "welded_vertices");
  EXPECT_EQ(d["repairs"][0]["count"].number, 3);
  EXPECT_EQ(d["statistics"]["working_faces"].number, 10);
  // No per-face extras unless the reply has them.
  EXPECT_FALSE(d.Has("face_initial_class"));
  EXPECT_FALSE(d.Has("face_k1"));
}

TEST(ResultJsonTest, FacePatchIsWrittenInReplyOrder) {
  absl::StatusOr<JsonValue> doc = WriteAndParse(MakeReply(), MakeContext());
  ASSERT_THAT(doc, IsOk());
  std::vector<double> ids;
  for (const JsonValue& v : (*doc)["face_patch"].array) ids.push_back(v.number);
  EXPECT_THAT(ids, ElementsAre(6, 0, 1, 2, 3, 4, 5, 0, 6, 6));
  // Every id appears in patches.
  std::set<double> patch_ids;
  for (const JsonValue& p : (*doc)["patches"].array) patch_ids.insert(p["id"].number);
  for (const double id : ids) EXPECT_TRUE(patch_ids.count(id)) << id;
}

TEST(ResultJsonTest, NumbersRoundTripAndNonFiniteBecomesNull) {
  absl::StatusOr<JsonValue> doc = WriteAndParse(MakeReply(), MakeContext());
  ASSERT_THAT(doc, IsOk());
  const JsonValue& patches = (*doc)["patches"];
  EXPECT_EQ(Bits(patches[0]["area"].number), Bits(0.1));
  EXPECT_EQ(Bits(patches[1]["area"].number), Bits(0.1 + 0.2));
  EXPECT_EQ(Bits(patches[0]["rms_error"].number), Bits(1.0 / 3.0));
  EXPECT_EQ(Bits(patches[0]["max_error"].number), Bits(1e-300));
  EXPECT_EQ(Bits(patches[1]["params"]["radius"].number), Bits(6.000000000000001));
  EXPECT_EQ(Bits(patches[2]["params"]["half_angle"].number), Bits(0.5235987755982988));
  EXPECT_TRUE(patches[4]["params"]["minor_radius"].is_null());
  EXPECT_EQ(patches[0]["params"]["point"][1].number_text, "0.2");
}

TEST(ResultJsonTest, RequestedPerFaceArraysAreWritten) {
  SegmentReply reply = MakeReply();
  reply.face_initial_class = {1, 2, 3, 1, 1, 1, 1, 1, 2, 2};
  reply.face_k1.assign(10, 0.5f);
  reply.face_k2.assign(10, -0.25f);
  absl::StatusOr<JsonValue> doc = WriteAndParse(reply, MakeContext());
  ASSERT_THAT(doc, IsOk());
  ASSERT_EQ((*doc)["face_initial_class"].array.size(), 10u);
  EXPECT_EQ((*doc)["face_initial_class"][2].number, 3);
  EXPECT_EQ((*doc)["face_k2"][9].number, -0.25);
}

TEST(ResultJsonTest, FaceCountMismatchIsInvalidArgument) {
  ResultJsonContext c = MakeContext();
  c.faces = 11;
  std::ostringstream out;
  EXPECT_THAT(WriteResultJson(out, MakeReply(), c),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("11 faces")));
  SegmentReply reply = MakeReply();
  reply.face_k1.assign(3, 0.f);
  EXPECT_THAT(WriteResultJson(out, reply, MakeContext()),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("curvatures")));
}

TEST(ResultJsonTest, EnumKeysComeFromTheProtoNames) {
  EXPECT_EQ(StageKey(v1::STAGE_SUPERFACET_LABELLING), "superfacet_labelling");
  EXPECT_EQ(StageKey(static_cast<v1::Stage>(99)), "stage_99");
  EXPECT_EQ(PatchClassKey(v1::PATCH_CLASS_FREEFORM), "freeform");
  EXPECT_EQ(PatchClassKey(v1::PATCH_CLASS_UNSPECIFIED), "unspecified");
  EXPECT_EQ(RepairKindKey(v1::REPAIR_KIND_NON_MANIFOLD_EDGES), "non_manifold_edges");
}

class ResultJsonFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("blendseg_result_json_" + std::to_string(getpid()));
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::filesystem::path dir_;
};

TEST_F(ResultJsonFileTest, FileIsValidJsonAndNoTemporaryIsLeft) {
  const std::string path = (dir_ / "result.json").string();
  ASSERT_THAT(WriteResultJsonFile(path, MakeReply(), MakeContext()), IsOk());
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  absl::StatusOr<JsonValue> doc = ParseJsonFile(path);
  ASSERT_THAT(doc, IsOk());
  EXPECT_EQ((*doc)["face_patch"].array.size(), 10u);

  // A second, independent parser: Python's json module, when present.
  if (access("/usr/bin/python3", X_OK) == 0) {
    const std::string cmd =
        "/usr/bin/python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); "
        "sys.exit(0 if len(d[\"face_patch\"]) == d[\"mesh\"][\"faces\"] else 3)' '" +
        path + "'";
    const int rc = std::system(cmd.c_str());
    ASSERT_TRUE(WIFEXITED(rc));
    EXPECT_EQ(WEXITSTATUS(rc), 0);
  }
}

TEST_F(ResultJsonFileTest, UnwritableDirectoryIsAnError) {
  const std::string path = (dir_ / "missing" / "result.json").string();
  EXPECT_THAT(WriteResultJsonFile(path, MakeReply(), MakeContext()),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("missing")));
}

TEST_F(ResultJsonFileTest, LargeFacePatchArrayIsWrittenCompletely) {
  SegmentReply reply = MakeReply();
  const size_t n = 200'000;
  reply.face_patch.resize(n);
  for (size_t i = 0; i < n; ++i) reply.face_patch[i] = static_cast<uint32_t>(i % 7);
  ResultJsonContext c = MakeContext();
  c.faces = n;
  const std::string path = (dir_ / "big.json").string();
  ASSERT_THAT(WriteResultJsonFile(path, reply, c), IsOk());
  absl::StatusOr<JsonValue> doc = ParseJsonFile(path);
  ASSERT_THAT(doc, IsOk());
  const JsonValue& fp = (*doc)["face_patch"];
  ASSERT_EQ(fp.array.size(), n);
  EXPECT_EQ(fp[n - 1].number, static_cast<double>((n - 1) % 7));
}

}  // namespace
}  // namespace blendseg::client
