// Hostile requests against the whole service: BlendSegServer started
// in-process on 127.0.0.1:0 with the real pipeline and ONE worker (so that a
// job that keeps its worker busy shows), driven by the reference client.
//
// Every case sends one request that a careless or malicious client could
// send (malformed Draco, absurd coordinates, degenerate meshes, every option
// at NaN / inf / 0 / negative / huge, absurd edit profiles and id lists) and
// asserts that
//  - the status is one the case expects: INVALID_ARGUMENT,
//    FAILED_PRECONDITION, NOT_FOUND, RESOURCE_EXHAUSTED, or OK for an input
//    the pipeline can legitimately process; never INTERNAL or UNKNOWN, and an
//    error names the field when the case says which;
//  - the answer came within the case's time bound (kAnswerBound for
//    Segment, kEditAnswerBound for Edit) and the process's peak RSS grew by
//    less than its bound;
//  - health stays SERVING and the next ordinary request (a 108-face cube) is
//    served within kFollowUpBound.
//
// Cases whose fix has not landed yet are skipped until it has: see Fix /
// kLanded in testing/hostile_case.h (BLENDSEG_HOSTILE_PENDING=1 in the
// environment runs them anyway, to see them fail). hostile_ranges_test.cc
// adds every option at the ends of its range.
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <ostream>
#include <limits>
#include <memory>
#include <random>
#include <set>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/match.h"
#include "absl/strings/str_join.h"
#include "blendseg/v1/blendseg.pb.h"
#include "client.h"
#include "mesh/draco_codec.h"
#include "server/server.h"
#include "server/test_support.h"
#include "shapes/shapes.h"
#include "testing/hostile_case.h"
#include "testing/loopback.h"
#include "testing/option_fields.h"
#include "testing/status_matchers.h"

namespace blendseg::server::hostile {
namespace {

using ::blendseg::testing::DracoPointCloud;
using ::blendseg::testing::MakeSubdividedCube;
using ::blendseg::testing::OptionField;
using ::testing::HasSubstr;


// ---------------------------------------------------------------------------
// Malformed Draco.

std::string EncodedCube(bool edgebreaker) {
  DracoEncodeOptions options;
  options.preserve_order = !edgebreaker;
  absl::StatusOr<std::string> bytes = EncodeDraco(MakeSubdividedCube(3), options);
  return bytes.ok() ? *bytes : std::string();
}

std::string RandomBytes(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::string out(n, '\0');
  for (char& c : out) c = static_cast<char>(rng() & 0xff);
  return out;
}

void AppendVarint(std::string* out, uint64_t value) {
  do {
    uint8_t byte = value & 0x7f;
    value >>= 7;
    if (value != 0) byte |= 0x80;
    out->push_back(static_cast<char>(byte));
  } while (value != 0);
}

// A Draco 2.2 mesh header (magic, version, TRIANGULAR_MESH, `method`, no
// flags) followed by the connectivity counts it declares and nothing else:
// a decoder that sizes its tables from them before reading allocates
// faces * 12 bytes for a few dozen.
std::string DeclaringCounts(bool edgebreaker, uint64_t faces, uint64_t vertices) {
  std::string out = "DRACO";
  out += static_cast<char>(2);  // major
  out += static_cast<char>(2);  // minor
  out += static_cast<char>(1);  // TRIANGULAR_MESH
  out += static_cast<char>(edgebreaker ? 1 : 0);
  out += std::string(2, '\0');  // flags
  if (edgebreaker) {
    out += static_cast<char>(0);  // traversal
    AppendVarint(&out, vertices);
    AppendVarint(&out, faces);
  } else {
    AppendVarint(&out, faces);
    AppendVarint(&out, vertices);
  }
  out += std::string(16, '\0');
  return out;
}

std::vector<std::pair<std::string, std::string>> FuzzRegressionInputs() {
  std::vector<std::pair<std::string, std::string>> out;
  const std::filesystem::path dir =
      std::filesystem::path(BLENDSEG_SOURCE_DIR) / "tests/fuzz/regressions/draco_decode";
  std::error_code error;
  for (const auto& entry : std::filesystem::directory_iterator(dir, error)) {
    if (!entry.is_regular_file() || entry.path().filename() == "README.md") continue;
    std::ifstream in(entry.path(), std::ios::binary);
    out.emplace_back(entry.path().filename().string(),
                     std::string(std::istreambuf_iterator<char>(in), {}));
  }
  std::sort(out.begin(), out.end());
  return out;
}


std::vector<HostileCase> MalformedDracoCases() {
  std::vector<HostileCase> cases;
  auto draco = [&](std::string name, std::string bytes, std::set<Code> expected = Refused()) {
    HostileCase c = SegmentCase(std::move(name), [bytes] { return DracoRequest(bytes); },
                                std::move(expected));
    c.rss_growth_mb = 256;
    cases.push_back(std::move(c));
  };
  draco("Empty", "");
  for (bool edgebreaker : {false, true}) {
    const std::string full = EncodedCube(edgebreaker);
    const std::string kind = edgebreaker ? "Edgebreaker" : "Sequential";
    for (size_t at : {size_t{1}, size_t{5}, size_t{8}, size_t{11}, size_t{13}, size_t{20},
                      full.size() / 2, full.size() - 1}) {
      draco(absl::StrCat(kind, "TruncatedTo", at, "Bytes"), full.substr(0, at));
    }
    draco(kind + "RandomBytesAfterTheHeader", full.substr(0, 11) + RandomBytes(1024, 7));
    draco(kind + "EveryBodyByteFlipped", [&] {
      std::string bytes = full;
      for (size_t i = 11; i < bytes.size(); ++i) bytes[i] = static_cast<char>(~bytes[i]);
      return bytes;
    }(), Processable());
    draco(kind + "Declares2Pow40Faces", DeclaringCounts(edgebreaker, uint64_t{1} << 40, 3));
    // Just below DecodeDraco's 50M-face cap, above the server's 5M max_faces.
    draco(kind + "Declares49999999FacesIn30Bytes", DeclaringCounts(edgebreaker, 49'999'999, 3));
  }
  draco("RandomBytes16", RandomBytes(16, 1));
  draco("RandomBytes64KiB", RandomBytes(64 << 10, 2));
  draco("WrongMagic", "DRACX" + EncodedCube(false).substr(5));
  draco("WrongVersion", [] {
    std::string bytes = EncodedCube(false);
    bytes[5] = 1;
    return bytes;
  }());
  draco("PointCloud", DracoPointCloud(16));
  for (const auto& [name, bytes] : FuzzRegressionInputs()) {
    draco("FuzzRegression_" + TestName(name), bytes, Processable());
  }
  return cases;
}

// ---------------------------------------------------------------------------
// Coordinates and degenerate meshes.

std::vector<HostileCase> CoordinateCases() {
  std::vector<HostileCase> cases;
  auto raw = [&](std::string name, Mesh mesh, std::set<Code> expected) {
    cases.push_back(SegmentCase(std::move(name), [mesh] { return RawRequest(mesh); },
                                std::move(expected)));
  };
  // The pipeline is scale-invariant: a valid part at any float scale is a
  // valid part.
  raw("BlendBoxScaled1e30", Scaled(BlendBox(), 1e30), {Code::kOk});
  raw("BlendBoxScaled1eMinus30", Scaled(BlendBox(), 1e-30), {Code::kOk});
  raw("BlendBoxScaled1e36NearFloatMax", Scaled(BlendBox(), 1e36), {Code::kOk});
  raw("BlendBoxScaled1eMinus36", Scaled(BlendBox(), 1e-36), {Code::kOk});
  raw("BlendBoxOffsetBy1e30", Scaled(BlendBox(), 1.0, Eigen::Vector3d(1e30, 0, 0)), Processable());
  raw("HugeAndTinyPartsInOneMesh",
      Joined(Scaled(BlendBox(), 1e30), Scaled(BlendBox(), 1e-30)), Processable());
  raw("NormalAndTinyPartsInOneMesh", Joined(BlendBox(), Scaled(BlendBox(), 1e-30)),
      Processable());
  raw("FarTinyTriangleBesideTheBox",
      Joined(BlendBox(), MeshOf({{1e30, 0, 0}, {1e30, 1, 0}, {1e30, 0, 1}}, {{0, 1, 2}})),
      Processable());
  {
    Mesh far = BlendBox();
    far.positions.emplace_back(1e30, 1e30, 1e30);  // referenced by no face
    cases.push_back(Pending(
        SegmentCase("FarUnreferencedVertex", [far] { return RawRequest(far); }, {Code::kOk}),
        Fix::kTime, "an unreferenced vertex at 1e30 takes part in the scale of the mesh"));
  }
  return cases;
}

std::vector<HostileCase> DegenerateMeshCases() {
  std::vector<HostileCase> cases;
  auto raw = [&](std::string name, Mesh mesh) {
    cases.push_back(SegmentCase(std::move(name), [mesh] { return RawRequest(mesh); },
                                Processable()));
  };
  raw("OneTriangle", MeshOf({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 2}}));
  raw("CollinearFaces", MeshOf({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}},
                               {{0, 1, 2}, {1, 2, 3}, {0, 2, 3}, {0, 1, 3}}));
  raw("TwoDisjointTriangles",
      MeshOf({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {10, 10, 10}, {11, 10, 10}, {10, 11, 10}},
             {{0, 1, 2}, {3, 4, 5}}));
  raw("AllFacesIdentical",
      MeshOf({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, std::vector<Triangle>(1000, {0, 1, 2})));
  raw("ZeroAreaAllVerticesAtOnePoint",
      MeshOf(std::vector<Eigen::Vector3d>(4, Eigen::Vector3d(1, 2, 3)),
             {{0, 1, 2}, {0, 2, 3}, {0, 3, 1}, {1, 3, 2}}));
  raw("RepeatedCornersOnly", MeshOf({{0, 0, 0}, {1, 0, 0}}, {{0, 0, 1}, {1, 1, 0}}));
  raw("FlatFanOfSlivers", [] {
    Mesh mesh;
    mesh.positions.emplace_back(0, 0, 0);
    for (int i = 0; i <= 200; ++i) mesh.positions.emplace_back(1.0, 1e-12 * i, 0);
    for (int i = 1; i <= 200; ++i) mesh.faces.push_back({0, i, i + 1});
    return mesh;
  }());
  raw("CubeWithEveryFaceTwiceOppositelyOriented", [] {
    Mesh mesh = MakeSubdividedCube(3);
    const size_t n = mesh.faces.size();
    for (size_t f = 0; f < n; ++f) {
      mesh.faces.push_back({mesh.faces[f][0], mesh.faces[f][2], mesh.faces[f][1]});
    }
    return mesh;
  }());
  return cases;
}

// ---------------------------------------------------------------------------
// Every option field at hostile values.

struct FieldValue {
  std::string name;
  double value;
};

std::vector<FieldValue> HostileValues(const OptionField& option) {
  using google::protobuf::FieldDescriptor;
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  constexpr double kInf = std::numeric_limits<double>::infinity();
  switch (option.field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
    case FieldDescriptor::CPPTYPE_FLOAT:
      return {{"NaN", kNaN}, {"PlusInf", kInf}, {"MinusInf", -kInf},
              {"Zero", 0.0},  {"Negative", -1.0}, {"Huge", 1e300}};
    case FieldDescriptor::CPPTYPE_INT32:
    case FieldDescriptor::CPPTYPE_INT64:
      return {{"Zero", 0.0}, {"Negative", -1.0}, {"Lowest", -1e300}, {"Huge", 1e300}};
    case FieldDescriptor::CPPTYPE_UINT32:
    case FieldDescriptor::CPPTYPE_UINT64: return {{"Zero", 0.0}, {"Huge", 1e300}};
    case FieldDescriptor::CPPTYPE_ENUM: return {{"UnknownNegative", -1.0}, {"Unknown99", 99.0}};
    case FieldDescriptor::CPPTYPE_BOOL: return {{"False", 0.0}, {"True", 1.0}};
    default: return {};
  }
}

bool IsNonFinite(double value) { return !std::isfinite(value); }


// One case per (field, value) of `descriptor`, which `apply` sets in a
// request built by `base`.
template <typename Request>
std::vector<HostileCase> OptionCases(
    const std::string& prefix, const google::protobuf::Descriptor* descriptor,
    std::function<Request()> base,
    std::function<google::protobuf::Message*(Request*)> options_of,
    const std::set<Code>& processable) {
  std::vector<HostileCase> cases;
  for (const OptionField& option : testing::OptionFieldsOf(descriptor)) {
    for (const FieldValue& v : HostileValues(option)) {
      auto build = [base, options_of, option, value = v.value] {
        Request request = base();
        testing::SetOptionField(options_of(&request), option, value);
        return request;
      };
      const bool non_finite = IsNonFinite(v.value) &&
                              (option.field->cpp_type() ==
                                   google::protobuf::FieldDescriptor::CPPTYPE_DOUBLE ||
                               option.field->cpp_type() ==
                                   google::protobuf::FieldDescriptor::CPPTYPE_FLOAT);
      const bool unknown_enum =
          option.field->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_ENUM;
      HostileCase c;
      c.name = TestName(absl::StrCat(prefix, option.path, "_", v.name));
      if constexpr (std::is_same_v<Request, v1::SegmentRequest>) {
        c.segment = build;
      } else {
        c.edit = build;
        c.bound = kEditAnswerBound;
      }
      if (non_finite || unknown_enum) {
        c.expected = Refused();
        c.names = option.field->name();
      } else {
        c.expected = processable;
      }
      cases.push_back(std::move(c));
    }
  }
  return cases;
}

// The non-finite options main (8d84dfd) accepts, all in blend_fitting.
const std::set<std::string>& NonFiniteAcceptedOnMain() {
  static const std::set<std::string>* const names = new std::set<std::string>{
      "blend_fitting_beta2_PlusInf",           "blend_fitting_radius_tolerance_PlusInf",
      "blend_fitting_node_spacing_PlusInf",    "blend_fitting_split_angle_PlusInf",
      "blend_fitting_profile_threshold_PlusInf", "blend_fitting_radius_smoothness_NaN",
      "blend_fitting_radius_smoothness_PlusInf", "blend_fitting_radius_smoothness_MinusInf"};
  return *names;
}

std::vector<HostileCase> SegmentOptionCases() {
  std::vector<HostileCase> cases = OptionCases<v1::SegmentRequest>(
      "", v1::SegmentOptions::descriptor(), [] { return RawRequest(BlendBox()); },
      [](v1::SegmentRequest* r) -> google::protobuf::Message* { return r->mutable_options(); },
      Processable());
  for (HostileCase& c : cases) {
    if (NonFiniteAcceptedOnMain().count(c.name)) {
      c = Pending(std::move(c), Fix::kValidation, "a non-finite option is accepted and run");
    }
  }
  return cases;
}

std::vector<HostileCase> EditOptionCases() {
  std::vector<HostileCase> cases = OptionCases<v1::EditRequest>(
      "edit_options_", v1::EditOptions::descriptor(), [] { return SetRadiusOnBlendBox(); },
      [](v1::EditRequest* r) -> google::protobuf::Message* { return r->mutable_edit_options(); },
      EditOutcomes());
  // The operations' own numbers, through the same enumeration: each case
  // sets that operation (the oneof) by setting its field.
  for (const auto& [op, descriptor] :
       std::vector<std::pair<std::string, const google::protobuf::Descriptor*>>{
           {"set_radius", v1::SetRadius::descriptor()},
           {"scale_radius", v1::ScaleRadius::descriptor()},
           {"add_blends", v1::AddBlends::descriptor()}}) {
    const google::protobuf::FieldDescriptor* op_field =
        v1::EditRequest::descriptor()->FindFieldByName(op);
    std::vector<HostileCase> more = OptionCases<v1::EditRequest>(
        op + "_", descriptor,
        [] {
          v1::EditRequest request;
          *request.mutable_mesh() = ToRawMesh(BlendBox());
          return request;
        },
        [op_field](v1::EditRequest* r) -> google::protobuf::Message* {
          google::protobuf::Message* message = r->GetReflection()->MutableMessage(r, op_field);
          // add_blends needs a radius when the hostile field is another one.
          if (auto* add = dynamic_cast<v1::AddBlends*>(message)) add->set_radius(2);
          return message;
        },
        EditOutcomes());
    // Every operation number is a length, a factor or an angle > 0.
    for (HostileCase& c : more) {
      if (absl::EndsWith(c.name, "_Zero") || absl::EndsWith(c.name, "_Negative")) {
        c.expected = Refused();
      }
      if (c.expected == Refused()) {
        const std::string field = c.name.substr(op.size() + 1, c.name.rfind('_') - op.size() - 1);
        c.names = absl::StrCat(op, ".", field);
      }
      cases.push_back(std::move(c));
    }
  }
  return cases;
}

// ---------------------------------------------------------------------------
// Absurd profiles and id lists.

v1::EditRequest ProfileOnBlendBox(const std::vector<std::pair<double, double>>& samples) {
  v1::EditRequest request;
  *request.mutable_mesh() = ToRawMesh(BlendBox());
  v1::RadiusProfileEdit* profile = request.mutable_radius_profile();
  for (const auto& [t, radius] : samples) {
    v1::RadiusSample* sample = profile->add_samples();
    sample->set_t(t);
    sample->set_radius(radius);
  }
  return request;
}

std::vector<std::pair<double, double>> Ramp(size_t n, double r0 = 2.0, double r1 = 3.0) {
  std::vector<std::pair<double, double>> out;
  for (size_t i = 0; i < n; ++i) {
    const double t = n == 1 ? 0.0 : static_cast<double>(i) / static_cast<double>(n - 1);
    out.emplace_back(t, r0 + (r1 - r0) * t);
  }
  return out;
}

std::vector<HostileCase> ProfileCases() {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  std::vector<HostileCase> cases;
  auto profile = [&](std::string name, std::vector<std::pair<double, double>> samples,
                     std::set<Code> expected, std::string names = "radius_profile") {
    cases.push_back(EditCase(std::move(name), [samples] { return ProfileOnBlendBox(samples); },
                             std::move(expected), std::move(names)));
  };
  profile("NoSamples", {}, Refused());
  profile("OneSample", Ramp(1), Refused());
  profile("TwoSamples", Ramp(2), EditOutcomes());
  profile("MillionSamples", Ramp(1'000'000), EditOutcomes());
  profile("TOutOfOrder", {{0, 2}, {0.7, 2}, {0.3, 2}, {1, 2}}, Refused());
  profile("TRepeated", {{0, 2}, {0.5, 2}, {0.5, 3}, {1, 2}}, Refused());
  profile("TBelowZero", {{-0.5, 2}, {1, 2}}, Refused());
  profile("TAboveOne", {{0, 2}, {1.5, 2}}, Refused());
  profile("TNaN", {{0, 2}, {kNaN, 2}, {1, 2}}, Refused());
  profile("RadiusZero", {{0, 2}, {1, 0}}, Refused());
  profile("RadiusNegative", {{0, -2}, {1, 2}}, Refused());
  profile("RadiusNaN", {{0, 2}, {1, kNaN}}, Refused());
  profile("RadiusInf", {{0, 2}, {1, std::numeric_limits<double>::infinity()}}, Refused());
  profile("Radius1e300", {{0, 1e300}, {1, 1e300}}, EditOutcomes());
  profile("RadiusTiny1eMinus300", {{0, 1e-300}, {1, 1e-300}}, EditOutcomes());
  // Found by fuzz_pipeline (tests/fuzz/found/pipeline/add-blends-internal-stitch):
  // new blends of r 1.0625 on a coarse sharp box (edge 4.4) ended INTERNAL;
  // an edit the method cannot make there is FAILED_PRECONDITION (or done).
  cases.push_back(
      EditCase("AddBlendsOnACoarseSharpBox",
               [] {
                 RoundedBoxSpec spec;
                 spec.size = Eigen::Vector3d(20, 18, 16);
                 spec.radius = 0;
                 spec.edge_length = std::sqrt(2 * (20 * 18 + 18 * 16 + 20 * 16) / 100.0);
                 v1::EditRequest request;
                 *request.mutable_mesh() = ToRawMesh(MakeRoundedBox(spec).mesh);
                 request.mutable_add_blends()->set_radius(17.0 / 16);
                 return request;
               },
               EditOutcomes()));
  // add_blends carries a profile too.
  cases.push_back(EditCase(
      "AddBlendsProfileTOutOfOrder",
      [] {
        v1::EditRequest request;
        *request.mutable_mesh() = ToRawMesh(MakeSubdividedCube(3));
        for (const auto& [t, r] : std::vector<std::pair<double, double>>{{0, 1}, {1, 1}, {0.5, 1}}) {
          v1::RadiusSample* sample = request.mutable_add_blends()->add_profile();
          sample->set_t(t);
          sample->set_radius(r);
        }
        return request;
      },
      Refused(), "add_blends.profile"));
  return cases;
}

v1::EditRequest IdsOnBlendBox(const std::vector<uint32_t>& ids) {
  v1::EditRequest request = SetRadiusOnBlendBox();
  for (uint32_t id : ids) request.add_patch_ids(id);
  return request;
}

std::vector<HostileCase> IdListCases() {
  std::vector<HostileCase> cases;
  auto ids = [&](std::string name, std::function<std::vector<uint32_t>()> make,
                 std::set<Code> expected, std::string names = "patch_ids") {
    cases.push_back(EditCase(std::move(name), [make] { return IdsOnBlendBox(make()); },
                             std::move(expected), std::move(names)));
  };
  ids("Empty", [] { return std::vector<uint32_t>{}; }, EditOutcomes(), "");
  ids("AboveInt32", [] { return std::vector<uint32_t>{0xffffffffu}; }, Refused());
  ids("Int32Max", [] { return std::vector<uint32_t>{0x7fffffffu}; }, {Code::kNotFound}, "");
  ids("OutOfRange", [] { return std::vector<uint32_t>{100000}; }, {Code::kNotFound}, "");
  ids("RepeatedPair", [] { return std::vector<uint32_t>{7, 7}; }, Refused());
  ids("MillionCopiesOfOneId", [] { return std::vector<uint32_t>(1'000'000, 7); }, Refused());
  ids("PlaneNotBlend", [] { return std::vector<uint32_t>{0}; },
      {Code::kFailedPrecondition, Code::kOk}, "");
  {
    HostileCase c = EditCase(
        "MillionDistinctIds",
        [] {
          std::vector<uint32_t> v(1'000'000);
          for (uint32_t i = 0; i < v.size(); ++i) v[i] = i;
          return IdsOnBlendBox(v);
        },
        {Code::kNotFound, Code::kInvalidArgument});
    cases.push_back(Pending(std::move(c), Fix::kValidation,
                            "patch_ids repeats are found in O(n^2) before the job is queued"));
  }
  {
    HostileCase c = EditCase(
        "MillionIdsTheLastRepeatingTheFirst",
        [] {
          std::vector<uint32_t> v(1'000'000);
          for (uint32_t i = 0; i + 1 < v.size(); ++i) v[i] = i;
          v.back() = 0;
          return IdsOnBlendBox(v);
        },
        Refused(), "patch_ids");
    cases.push_back(Pending(std::move(c), Fix::kValidation,
                            "patch_ids repeats are found in O(n^2) before the job is queued"));
  }
  return cases;
}


TEST_P(HostileTest, IsAnsweredInTimeAndTheServerKeepsServing) {
  const HostileCase& c = GetParam();
  if (!kLanded[static_cast<int>(c.pending)] && !RunPending()) {
    GTEST_SKIP() << FixName(c.pending) << " has not landed: " << c.finding;
  }
  v1::SegmentRequest segment;
  v1::EditRequest edit;
  if (c.segment) segment = c.segment();
  if (c.edit) edit = c.edit();
  const int64_t rss_before = PeakRssMb();

  const Clock::time_point start = Clock::now();
  const absl::Status status = c.segment ? loopback_.client->Segment(segment).status()
                                        : loopback_.client->Edit(edit).status();
  const auto elapsed = std::chrono::duration_cast<milliseconds>(Clock::now() - start);
  const int64_t rss_growth = PeakRssMb() - rss_before;
  RecordProperty("code", absl::StatusCodeToString(status.code()));
  RecordProperty("elapsed_ms", static_cast<int>(elapsed.count()));
  if (status.code() == Code::kDeadlineExceeded || status.code() == Code::kUnavailable) {
    stalled_ = true;
  }

  std::vector<std::string> expected;
  for (Code code : c.expected) expected.push_back(absl::StatusCodeToString(code));
  EXPECT_TRUE(c.expected.count(status.code()))
      << "got " << status << "; expected one of " << absl::StrJoin(expected, ", ");
  if (!status.ok()) {
    EXPECT_FALSE(status.message().empty());
  }
  if (status.code() == Code::kInvalidArgument && !c.names.empty()) {
    EXPECT_THAT(std::string(status.message()), HasSubstr(c.names));
  }
  EXPECT_LT(elapsed, c.bound) << "answered " << status;
  if (rss_before >= 0) {
    EXPECT_LT(rss_growth, c.rss_growth_mb) << "peak RSS grew by " << rss_growth << " MB";
  }
  ExpectStillServing();
}


INSTANTIATE_TEST_SUITE_P(MalformedDraco, HostileTest, ::testing::ValuesIn(MalformedDracoCases()),
                         CaseName);
INSTANTIATE_TEST_SUITE_P(Coordinates, HostileTest, ::testing::ValuesIn(CoordinateCases()),
                         CaseName);
INSTANTIATE_TEST_SUITE_P(DegenerateMesh, HostileTest, ::testing::ValuesIn(DegenerateMeshCases()),
                         CaseName);
INSTANTIATE_TEST_SUITE_P(SegmentOptions, HostileTest, ::testing::ValuesIn(SegmentOptionCases()),
                         CaseName);
INSTANTIATE_TEST_SUITE_P(EditOptions, HostileTest, ::testing::ValuesIn(EditOptionCases()),
                         CaseName);
INSTANTIATE_TEST_SUITE_P(EditProfile, HostileTest, ::testing::ValuesIn(ProfileCases()),
                         CaseName);
INSTANTIATE_TEST_SUITE_P(EditPatchIds, HostileTest, ::testing::ValuesIn(IdListCases()),
                         CaseName);

}  // namespace
}  // namespace blendseg::server::hostile
