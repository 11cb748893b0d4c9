// Tests of --option NAME=VALUE (protobuf reflection over SegmentOptions) and
// of the CLI's usage errors (exit code 2, before any connection is made).
#include "option_path.h"

#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "blendseg/v1/blendseg.pb.h"
#include "cli.h"
#include "testing/status_matchers.h"

namespace blendseg::client {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::StatusIs;
using ::testing::AllOf;
using ::testing::Contains;
using ::testing::ElementsAre;
using ::testing::Field;
using ::testing::HasSubstr;
using ::testing::Not;

constexpr auto kInvalid = absl::StatusCode::kInvalidArgument;

TEST(OptionPathTest, SetsNestedDoubleFields) {
  v1::SegmentOptions options;
  ASSERT_THAT(SetOptionByPath(&options, "initial_labelling.sigma1=0.25"), IsOk());
  ASSERT_THAT(SetOptionByPath(&options, "curvature.neighbourhood_radius=3"), IsOk());
  ASSERT_TRUE(options.initial_labelling().has_sigma1());
  EXPECT_EQ(options.initial_labelling().sigma1(), 0.25);
  EXPECT_EQ(options.curvature().neighbourhood_radius(), 3.0);
  // Untouched optional fields stay unset (= server default).
  EXPECT_FALSE(options.initial_labelling().has_beta1());
}

TEST(OptionPathTest, LaterAssignmentWins) {
  v1::SegmentOptions options;
  ASSERT_THAT(SetOptionByPath(&options, "initial_labelling.xi=1"), IsOk());
  ASSERT_THAT(SetOptionByPath(&options, "initial_labelling.xi = 2e-1"), IsOk());
  EXPECT_EQ(options.initial_labelling().xi(), 0.2);
}

TEST(OptionPathTest, UnknownNameListsEveryValidName) {
  v1::SegmentOptions options;
  const absl::Status status = SetOptionByPath(&options, "initial_labelling.sigma=1");
  EXPECT_THAT(status, StatusIs(kInvalid, AllOf(HasSubstr("unknown option 'initial_labelling.sigma'"),
                                               HasSubstr("initial_labelling.sigma1 (double)"),
                                               HasSubstr("curvature.neighbourhood_radius"))));
  EXPECT_THAT(SetOptionByPath(&options, "nonsense=1"),
              StatusIs(kInvalid, HasSubstr("unknown option 'nonsense'")));
  // The failed call did not create the intermediate message.
  EXPECT_FALSE(options.has_initial_labelling());
}

TEST(OptionPathTest, BadValueNamesFieldTypeAndValue) {
  v1::SegmentOptions options;
  EXPECT_THAT(SetOptionByPath(&options, "initial_labelling.sigma1=abc"),
              StatusIs(kInvalid, AllOf(HasSubstr("initial_labelling.sigma1"),
                                       HasSubstr("double"), HasSubstr("'abc'"))));
  EXPECT_THAT(SetOptionByPath(&options, "initial_labelling.sigma1="),
              StatusIs(kInvalid, HasSubstr("not a number")));
  EXPECT_THAT(SetOptionByPath(&options, "initial_labelling.sigma1=0.5x"),
              StatusIs(kInvalid, HasSubstr("not a number")));
  EXPECT_THAT(SetOptionByPath(&options, "initial_labelling.sigma1=nan"),
              StatusIs(kInvalid, HasSubstr("finite")));
  EXPECT_THAT(SetOptionByPath(&options, "initial_labelling.sigma1=inf"),
              StatusIs(kInvalid, HasSubstr("finite")));
  EXPECT_FALSE(options.has_initial_labelling());
}

TEST(OptionPathTest, MalformedAssignmentsAreRejected) {
  v1::SegmentOptions options;
  EXPECT_THAT(SetOptionByPath(&options, "initial_labelling.sigma1"),
              StatusIs(kInvalid, HasSubstr("name=value")));
  EXPECT_THAT(SetOptionByPath(&options, "=1"), StatusIs(kInvalid, HasSubstr("no name")));
  EXPECT_THAT(SetOptionByPath(&options, "initial_labelling..sigma1=1"),
              StatusIs(kInvalid, HasSubstr("unknown option")));
  EXPECT_THAT(SetOptionByPath(&options, "initial_labelling.sigma1.x=1"),
              StatusIs(kInvalid, HasSubstr("not a group of options")));
  EXPECT_THAT(SetOptionByPath(&options, "curvature=1"),
              StatusIs(kInvalid, HasSubstr("is a group of options")));
}

TEST(OptionPathTest, EveryListedOptionCanBeSet) {
  const std::vector<OptionField> fields = ListOptionFields(v1::SegmentOptions::descriptor());
  EXPECT_THAT(fields, Contains(Field(&OptionField::path, "curvature.neighbourhood_radius")));
  EXPECT_THAT(fields, Contains(Field(&OptionField::path, "initial_labelling.sigma1")));
  for (const OptionField& f : fields) {
    SCOPED_TRACE(f.path);
    v1::SegmentOptions options;
    const std::string value = f.type_name == "bool" ? "true" : "1";
    EXPECT_THAT(SetOptionByPath(&options, f.path + "=" + value), IsOk());
    EXPECT_NE(options.ByteSizeLong(), 0u) << "nothing was set";
  }
}

// The parser is generic: other message types exercise the other field types.
TEST(OptionPathTest, ParsesBoolEnumIntegerStringAndRepeatedFields) {
  v1::ResultContent content;
  ASSERT_THAT(SetOptionByPath(&content, "face_patch=false"), IsOk());
  ASSERT_THAT(SetOptionByPath(&content, "face_curvature=YES"), IsOk());
  EXPECT_TRUE(content.has_face_patch());
  EXPECT_FALSE(content.face_patch());
  EXPECT_TRUE(content.face_curvature());
  EXPECT_THAT(SetOptionByPath(&content, "patches=maybe"),
              StatusIs(kInvalid, HasSubstr("true or false")));

  v1::Progress progress;
  ASSERT_THAT(SetOptionByPath(&progress, "stage=curvature"), IsOk());
  EXPECT_EQ(progress.stage(), v1::STAGE_CURVATURE);
  ASSERT_THAT(SetOptionByPath(&progress, "stage=STAGE_REPAIR"), IsOk());
  EXPECT_EQ(progress.stage(), v1::STAGE_REPAIR);
  ASSERT_THAT(SetOptionByPath(&progress, "stage=8"), IsOk());
  EXPECT_EQ(progress.stage(), v1::STAGE_FITTING);
  EXPECT_THAT(SetOptionByPath(&progress, "stage=99"),
              StatusIs(kInvalid, HasSubstr("STAGE_DECODE")));
  ASSERT_THAT(SetOptionByPath(&progress, "message= two words"), IsOk());
  EXPECT_EQ(progress.message(), " two words");

  v1::ServerLimits limits;
  ASSERT_THAT(SetOptionByPath(&limits, "max_faces=18446744073709551615"), IsOk());
  EXPECT_EQ(limits.max_faces(), 18446744073709551615ull);
  EXPECT_THAT(SetOptionByPath(&limits, "max_faces=-1"), StatusIs(kInvalid, HasSubstr("[0, 2^64)")));
  EXPECT_THAT(SetOptionByPath(&limits, "workers=4294967296"),
              StatusIs(kInvalid, HasSubstr("[0, 2^32)")));
  EXPECT_THAT(SetOptionByPath(&limits, "workers=1.5"), StatusIs(kInvalid, HasSubstr("workers")));

  v1::BSpline spline;
  ASSERT_THAT(SetOptionByPath(&spline, "knots=0,0,0.5,1,1"), IsOk());
  EXPECT_THAT(spline.knots(), ElementsAre(0, 0, 0.5, 1, 1));
  ASSERT_THAT(SetOptionByPath(&spline, "knots=2"), IsOk());  // replaces
  EXPECT_THAT(spline.knots(), ElementsAre(2));
  EXPECT_THAT(SetOptionByPath(&spline, "knots=1,x"), StatusIs(kInvalid, HasSubstr("'x'")));
  EXPECT_THAT(spline.knots(), ElementsAre(2));  // unchanged by the failure
  // Repeated messages have no path syntax.
  EXPECT_THAT(ListOptionFields(v1::BSpline::descriptor()),
              Not(Contains(Field(&OptionField::path, "control_points.x"))));

  v1::SegmentRequest request;
  ASSERT_THAT(SetOptionByPath(&request, "options.initial_labelling.beta1=2"), IsOk());
  EXPECT_EQ(request.options().initial_labelling().beta1(), 2.0);
}

TEST(OptionPathTest, ListOptionValuesShowsSetAndUnsetFields) {
  v1::SegmentOptions options;
  options.mutable_initial_labelling()->set_sigma1(0.3);
  const std::vector<OptionValue> values = ListOptionValues(options);
  std::map<std::string, std::string> by_path;
  for (const OptionValue& v : values) by_path[v.path] = v.value;
  EXPECT_EQ(by_path["initial_labelling.sigma1"], "0.3");
  EXPECT_EQ(by_path["initial_labelling.beta1"], "(unset)");
  EXPECT_EQ(by_path["curvature.neighbourhood_radius"], "(unset)");
  EXPECT_EQ(values.size(), ListOptionFields(v1::SegmentOptions::descriptor()).size());
}

// RunCli with captured streams.
struct CliRun {
  int code = -1;
  std::string out, err;
};
CliRun RunCli(const std::vector<std::string>& args) {
  std::ostringstream out, err;
  CliRun r;
  r.code = RunCli(args, CliStreams{out, err, false});
  r.out = out.str();
  r.err = err.str();
  return r;
}

TEST(CliUsageTest, UnknownOptionExitsTwoAndListsValidNames) {
  // --option is parsed before the input is read or the server contacted.
  const CliRun r = RunCli({"segment", "/nonexistent.ply", "--out", "/tmp/x", "--option",
                        "initial_labelling.sigma=1"});
  EXPECT_EQ(r.code, kExitUsage);
  EXPECT_THAT(r.err, HasSubstr("error: unknown option 'initial_labelling.sigma'"));
  EXPECT_THAT(r.err, HasSubstr("initial_labelling.sigma1"));
}

TEST(CliUsageTest, BadOptionValueExitsTwo) {
  const CliRun r = RunCli({"segment", "/nonexistent.ply", "--out", "/tmp/x",
                        "--option=curvature.neighbourhood_radius=wide"});
  EXPECT_EQ(r.code, kExitUsage);
  EXPECT_THAT(r.err, HasSubstr("curvature.neighbourhood_radius (double)"));
}

TEST(CliUsageTest, BadCommandLinesExitTwo) {
  const std::vector<std::vector<std::string>> bad = {
      {},
      {"frobnicate"},
      {"segment", "/nonexistent.ply"},                                  // no --out
      {"segment", "--out", "/tmp/x"},                                   // no input
      {"segment", "a.ply", "b.ply", "--out", "/tmp/x"},                 // two inputs
      {"segment", "a.ply", "--out", "/tmp/x", "--timeout", "0"},        // bad timeout
      {"segment", "a.ply", "--out", "/tmp/x", "--timeout", "soon"},
      {"segment", "a.ply", "--out", "/tmp/x", "--quantization-bits", "31"},
      {"segment", "a.ply", "--out", "/tmp/x", "--lb", "random"},
      {"segment", "a.ply", "--out", "/tmp/x", "--colour"},              // unknown flag
      {"segment", "a.ply", "--out"},                                    // missing value
      {"bench", "--server", "127.0.0.1:1"},                              // no inputs
      {"bench", "a.ply", "--repeat", "0"},
      {"sample"},
      {"sample", "x.ply", "--radius", "30"},                            // 2r >= size
      {"health", "extra"},
  };
  for (const std::vector<std::string>& args : bad) {
    SCOPED_TRACE(::testing::PrintToString(args));
    const CliRun r = RunCli(args);
    EXPECT_EQ(r.code, kExitUsage);
    EXPECT_THAT(r.err, HasSubstr("error: ")) << r.err;
  }
}

TEST(CliUsageTest, HelpAndVersionExitZero) {
  CliRun r = RunCli({"help"});
  EXPECT_EQ(r.code, kExitOk);
  EXPECT_THAT(r.out, HasSubstr("blendseg segment INPUT"));
  r = RunCli({"segment", "--help"});
  EXPECT_EQ(r.code, kExitOk);
  r = RunCli({"version"});
  EXPECT_EQ(r.code, kExitOk);
  EXPECT_THAT(r.out, HasSubstr("blendseg "));
}

TEST(CliUsageTest, MissingInputFileIsFailureNotUsage) {
  const CliRun r = RunCli({"segment", "/nonexistent/part.ply", "--out", "/tmp/blendseg_never"});
  EXPECT_EQ(r.code, kExitFailure);
  EXPECT_THAT(r.err, HasSubstr("error: NOT_FOUND: "));
  EXPECT_THAT(r.err, HasSubstr("/nonexistent/part.ply"));
}

TEST(CliUsageTest, FormatErrorIsCodeNameAndMessage) {
  EXPECT_EQ(FormatError(absl::InvalidArgumentError("mesh has no faces")),
            "error: INVALID_ARGUMENT: mesh has no faces");
  EXPECT_EQ(FormatError(absl::DeadlineExceededError("late")), "error: DEADLINE_EXCEEDED: late");
}

}  // namespace
}  // namespace blendseg::client
