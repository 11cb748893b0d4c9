// Tests of the option range table (pipeline/option_ranges.h) against the
// public proto, and of the request checks the server makes before queueing:
// every option's range, NaN and infinities, and the size of patch_ids. The
// loopback tests start the service on 127.0.0.1:0 with a runner that counts
// its calls, so that "refused before queueing" is observable.
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "blendseg/v1/blendseg.grpc.pb.h"
#include "editing/edit_validation.h"
#include "pipeline/option_ranges.h"
#include "pipeline/segment.h"
#include "server/convert.h"
#include "server/server.h"
#include "server/test_support.h"
#include "testing/status_matchers.h"

namespace blendseg::server {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::kWaitLimit;
using ::blendseg::testing::MakeSubdividedCube;
using ::blendseg::testing::ToRawMesh;
using ::google::protobuf::Descriptor;
using ::google::protobuf::FieldDescriptor;
using ::google::protobuf::Message;
using ::testing::HasSubstr;

constexpr char kEditPrefix[] = "edit_options.";

// ---------------------------------------------------------------------------
// Option fields by path, through the descriptor.

// LeafPaths lists every non-message field reachable through singular
// message fields, as dotted paths.
void LeafPaths(const Descriptor* descriptor, const std::string& prefix,
               std::vector<const FieldDescriptor*>* fields, std::vector<std::string>* paths) {
  for (int i = 0; i < descriptor->field_count(); ++i) {
    const FieldDescriptor* field = descriptor->field(i);
    const std::string path = absl::StrCat(prefix, field->name());
    if (field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
      LeafPaths(field->message_type(), path + ".", fields, paths);
    } else {
      fields->push_back(field);
      paths->push_back(path);
    }
  }
}

// FieldAt walks `path` from `root`, creating the messages on the way;
// returns the leaf field and its message, or a null field for a bad path.
std::pair<Message*, const FieldDescriptor*> FieldAt(Message* root, const std::string& path) {
  Message* msg = root;
  const std::vector<std::string> parts = absl::StrSplit(path, '.');
  for (size_t i = 0; i < parts.size(); ++i) {
    const FieldDescriptor* field = msg->GetDescriptor()->FindFieldByName(parts[i]);
    if (field == nullptr) return {nullptr, nullptr};
    if (i + 1 == parts.size()) return {msg, field};
    msg = msg->GetReflection()->MutableMessage(msg, field);
  }
  return {nullptr, nullptr};
}

// SetByPath sets the field at `path` to `value` (converted to the field's
// type; enums by number, also numbers the enum does not declare).
void SetByPath(Message* root, const std::string& path, double value) {
  auto [msg, field] = FieldAt(root, path);
  ASSERT_NE(field, nullptr) << path;
  const google::protobuf::Reflection* r = msg->GetReflection();
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE: r->SetDouble(msg, field, value); break;
    case FieldDescriptor::CPPTYPE_INT32: r->SetInt32(msg, field, static_cast<int32_t>(value)); break;
    case FieldDescriptor::CPPTYPE_BOOL: r->SetBool(msg, field, value != 0); break;
    case FieldDescriptor::CPPTYPE_ENUM:
      r->SetEnumValue(msg, field, static_cast<int>(value));
      break;
    default: FAIL() << path << " has a type the option tests do not handle";
  }
}

double GetByPath(Message* root, const std::string& path) {
  auto [msg, field] = FieldAt(root, path);
  if (field == nullptr) return std::nan("");
  const google::protobuf::Reflection* r = msg->GetReflection();
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE: return r->GetDouble(*msg, field);
    case FieldDescriptor::CPPTYPE_INT32: return r->GetInt32(*msg, field);
    case FieldDescriptor::CPPTYPE_BOOL: return r->GetBool(*msg, field) ? 1 : 0;
    case FieldDescriptor::CPPTYPE_ENUM: return r->GetEnumValue(*msg, field);
    default: return std::nan("");
  }
}

bool IsEditRow(const OptionRange& range) {
  return std::string(range.field).rfind(kEditPrefix, 0) == 0;
}

// Path of a row inside its proto message (EditOptions rows lose their
// "edit_options." prefix).
std::string PathInMessage(const OptionRange& range) {
  return IsEditRow(range) ? std::string(range.field).substr(sizeof(kEditPrefix) - 1)
                          : std::string(range.field);
}

std::vector<OptionRange> AllRows() {
  std::vector<OptionRange> rows(SegmentOptionRanges().begin(), SegmentOptionRanges().end());
  rows.insert(rows.end(), EditOptionRanges().begin(), EditOptionRanges().end());
  return rows;
}

// InsideEnds gives the smallest and largest accepted value of a row: the
// ends themselves, or the next representable value inside an open end.
std::vector<double> InsideEnds(const OptionRange& range) {
  return {range.min_open ? std::nextafter(range.min, range.max) : range.min,
          range.max_open ? std::nextafter(range.max, range.min) : range.max};
}

// OutsideValues gives values a row refuses: NaN and infinities for double
// fields, and values just outside each end (the open end itself; one past
// an integer end; a little past a closed double end). A bool row has none
// beyond its type.
std::vector<double> OutsideValues(const OptionRange& range, const FieldDescriptor* field) {
  std::vector<double> out;
  if (field->cpp_type() == FieldDescriptor::CPPTYPE_BOOL) return out;
  if (field->cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE) {
    out = {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
           -std::numeric_limits<double>::infinity()};
  }
  auto past = [&](double end, double direction, bool open) {
    if (open) return end;
    if (range.integer) return end + direction;
    return end + direction * std::max(std::abs(end) * 1e-3, 1e-3);
  };
  out.push_back(past(range.min, -1, range.min_open));
  out.push_back(past(range.max, +1, range.max_open));
  return out;
}

// ---------------------------------------------------------------------------
// The table against the proto.

TEST(OptionRangeTableTest, EveryProtoOptionFieldHasARowAndEveryRowAField) {
  for (const bool edit : {false, true}) {
    const Descriptor* descriptor =
        edit ? v1::EditOptions::descriptor() : v1::SegmentOptions::descriptor();
    std::vector<const FieldDescriptor*> fields;
    std::vector<std::string> paths;
    LeafPaths(descriptor, edit ? kEditPrefix : "", &fields, &paths);
    std::set<std::string> rows;
    for (const OptionRange& range : edit ? EditOptionRanges() : SegmentOptionRanges()) {
      EXPECT_TRUE(rows.insert(range.field).second) << range.field << " has two rows";
    }
    for (size_t i = 0; i < paths.size(); ++i) {
      EXPECT_EQ(rows.count(paths[i]), 1u)
          << descriptor->full_name() << " field " << paths[i] << " has no range row";
      const OptionRange* range = FindOptionRange(paths[i]);
      if (range == nullptr) continue;
      const bool whole = fields[i]->cpp_type() != FieldDescriptor::CPPTYPE_DOUBLE;
      EXPECT_EQ(range->integer, whole) << paths[i] << ": integer flag and proto type differ";
      EXPECT_TRUE(std::isfinite(range->min) && std::isfinite(range->max)) << paths[i];
      EXPECT_LT(range->min, range->max) << paths[i];
    }
    EXPECT_EQ(rows.size(), paths.size()) << "rows without a proto field";
  }
}

TEST(OptionRangeTableTest, EveryDefaultLiesInsideItsRange) {
  EXPECT_THAT(ValidateSegmentOptions(SegmentOptions{}), IsOk());
  EXPECT_THAT(ValidateEditOptions(EditOptions{}), IsOk());
  // Field by field, as GetServerInfo reports the defaults.
  v1::SegmentOptions defaults = OptionsToProto(SegmentOptions{});
  for (const OptionRange& range : SegmentOptionRanges()) {
    EXPECT_THAT(CheckOptionValue(range, GetByPath(&defaults, range.field)), IsOk());
  }
}

// Every value a row accepts must pass every later check too (the stages'
// own preconditions, which the lib's validators also run).
TEST(OptionRangeTableTest, BothEndsOfEveryRangeAreAccepted) {
  for (const OptionRange& range : AllRows()) {
    for (double value : InsideEnds(range)) {
      SCOPED_TRACE(absl::StrCat(range.field, " = ", value));
      if (IsEditRow(range)) {
        v1::EditOptions options;
        ASSERT_NO_FATAL_FAILURE(SetByPath(&options, PathInMessage(range), value));
        EXPECT_THAT(EditOptionsFromProto(options), IsOk());
      } else {
        v1::SegmentOptions options;
        ASSERT_NO_FATAL_FAILURE(SetByPath(&options, range.field, value));
        EXPECT_THAT(OptionsFromProto(options), IsOk());
      }
    }
  }
}

// ---------------------------------------------------------------------------
// Loopback.

class OptionValidationServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ServerConfig config;
    config.listen = "127.0.0.1:0";
    config.workers = 1;
    config.max_queue = 2;
    config.shutdown_grace = std::chrono::milliseconds(5000);
    auto calls = calls_;
    // Counts the jobs that reach a worker; none of these tests' requests
    // should.
    SegmentRunner runner = [calls](const Mesh& mesh, const SegmentOptions& options,
                                   const SegmentOutputs& outputs, const MeshLimits& limits,
                                   const RunContext& context) {
      ++*calls;
      return RunSegmentation(mesh, options, outputs, limits, context);
    };
    absl::StatusOr<std::unique_ptr<BlendSegServer>> server =
        BlendSegServer::Start(config, std::move(runner));
    ASSERT_THAT(server, IsOk());
    server_ = *std::move(server);
    grpc::ChannelArguments args;
    args.SetMaxSendMessageSize(-1);
    args.SetMaxReceiveMessageSize(-1);
    stub_ = v1::BlendSegService::NewStub(grpc::CreateCustomChannel(
        absl::StrCat("127.0.0.1:", server_->port()), grpc::InsecureChannelCredentials(), args));
  }

  grpc::Status Segment(const v1::SegmentRequest& request) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
    auto reader = stub_->Segment(&context, request);
    v1::SegmentResponse response;
    while (reader->Read(&response)) ++responses_;
    return reader->Finish();
  }

  grpc::Status Edit(const v1::EditRequest& request) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
    auto reader = stub_->Edit(&context, request);
    v1::EditResponse response;
    while (reader->Read(&response)) ++responses_;
    return reader->Finish();
  }

  std::shared_ptr<std::atomic<int>> calls_ = std::make_shared<std::atomic<int>>(0);
  int responses_ = 0;
  std::unique_ptr<BlendSegServer> server_;
  std::unique_ptr<v1::BlendSegService::Stub> stub_;
};

const Mesh& Cube() {
  static const Mesh* const mesh = new Mesh(MakeSubdividedCube(3));
  return *mesh;
}

// Finding: e.g. blend_fitting.node_spacing = inf and
// curvature.neighbourhood_radius = 1e300 were queued (the latter held a
// worker for 79 s).
TEST_F(OptionValidationServiceTest, EveryOptionOutsideItsRangeIsRefusedNamingTheField) {
  v1::SegmentRequest segment;
  *segment.mutable_mesh() = ToRawMesh(Cube());
  v1::EditRequest edit;
  *edit.mutable_mesh() = ToRawMesh(Cube());
  edit.mutable_scale_radius()->set_scale(2);
  int checked = 0;
  for (const OptionRange& range : AllRows()) {
    const bool is_edit = IsEditRow(range);
    v1::EditOptions probe_edit;
    v1::SegmentOptions probe_segment;
    Message* probe = is_edit ? static_cast<Message*>(&probe_edit) : &probe_segment;
    const FieldDescriptor* field = FieldAt(probe, PathInMessage(range)).second;
    ASSERT_NE(field, nullptr) << range.field;
    for (double value : OutsideValues(range, field)) {
      SCOPED_TRACE(absl::StrCat(range.field, " = ", value));
      grpc::Status status;
      if (is_edit) {
        v1::EditRequest request = edit;
        ASSERT_NO_FATAL_FAILURE(
            SetByPath(request.mutable_edit_options(), PathInMessage(range), value));
        status = Edit(request);
      } else {
        v1::SegmentRequest request = segment;
        ASSERT_NO_FATAL_FAILURE(SetByPath(request.mutable_options(), range.field, value));
        status = Segment(request);
        // The same options in an Edit request.
        v1::EditRequest edit_request = edit;
        *edit_request.mutable_options() = request.options();
        const grpc::Status edit_status = Edit(edit_request);
        EXPECT_EQ(edit_status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
        EXPECT_THAT(edit_status.error_message(), HasSubstr(range.field));
      }
      EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
      EXPECT_THAT(status.error_message(), HasSubstr(range.field));
      ++checked;
    }
  }
  EXPECT_GT(checked, 100);
  EXPECT_EQ(calls_->load(), 0) << "a refused request reached a worker";
  EXPECT_EQ(responses_, 0) << "a refused request streamed something";
  // The server still serves.
  v1::SegmentRequest good = segment;
  EXPECT_TRUE(Segment(good).ok());
}

// Finding: an Edit with 1,000,000 patch_ids took 58 s before any answer
// (a linear search per id for repeats, on the gRPC thread).
TEST_F(OptionValidationServiceTest, AMillionPatchIdsAreRefusedAtOnce) {
  v1::EditRequest request;
  *request.mutable_mesh() = ToRawMesh(Cube());
  request.mutable_scale_radius()->set_scale(2);
  for (uint32_t id = 0; id < 1'000'000; ++id) request.add_patch_ids(id);
  const auto start = std::chrono::steady_clock::now();
  const grpc::Status status = Edit(request);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(),
              HasSubstr(absl::StrCat("patch_ids has 1000000 ids, more than the limit of ",
                                     kMaxEditPatchIds)));
  EXPECT_LT(seconds, 2.0);
  EXPECT_EQ(calls_->load(), 0);
}

// At the limit, the repeat check is a sort: the last id repeating the first
// is found at once.
TEST_F(OptionValidationServiceTest, ARepeatAmongTheMostPatchIdsIsFoundAtOnce) {
  v1::EditRequest request;
  *request.mutable_mesh() = ToRawMesh(Cube());
  request.mutable_scale_radius()->set_scale(2);
  for (uint32_t id = 1; id < kMaxEditPatchIds; ++id) request.add_patch_ids(id);
  request.add_patch_ids(1);
  const auto start = std::chrono::steady_clock::now();
  const grpc::Status status = Edit(request);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(),
              HasSubstr(absl::StrCat("patch_ids[", kMaxEditPatchIds - 1, "] = 1 repeats patch_ids[0]")));
  EXPECT_LT(seconds, 2.0);
  EXPECT_EQ(calls_->load(), 0);
}

}  // namespace
}  // namespace blendseg::server
