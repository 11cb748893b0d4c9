// Hostile-request suite, part 2: every option at both ends of its accepted
// range (answered OK in time: an accepted value must keep the job's work
// bounded) and just outside it (INVALID_ARGUMENT naming the field), read
// from lib's range table (pipeline/option_ranges.h) so that a new row is
// covered without editing this file. The cases, fixture and bounds are those
// of hostile_test.cc (testing/hostile_case.h).
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <set>
#include <string>
#include <type_traits>
#include <vector>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "absl/types/span.h"
#include "blendseg/v1/blendseg.pb.h"
#include "pipeline/option_ranges.h"
#include "testing/hostile_case.h"
#include "testing/option_fields.h"

namespace blendseg::server::hostile {
namespace {

using ::blendseg::testing::OptionField;

const OptionField* FieldAt(const std::vector<OptionField>& fields, const std::string& path) {
  for (const OptionField& field : fields) {
    if (field.path == path) return &field;
  }
  return nullptr;
}

// The accepted value at one end of `range` and the value just outside it
// (toward -inf at the low end, +inf at the high end).
struct RangeEnd {
  std::string name;  // "Min" / "Max"
  double inside;
  double outside;
};

std::vector<RangeEnd> EndsOf(const OptionRange& range) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  auto end = [&](const char* name, double bound, bool open, double toward_outside) {
    RangeEnd out{name, bound, bound};
    if (range.integer) {
      const double step = toward_outside > 0 ? 1.0 : -1.0;
      out.inside = open ? bound - step : bound;
      out.outside = open ? bound : bound + step;
    } else {
      out.inside = open ? std::nextafter(bound, -toward_outside) : bound;
      out.outside = open ? bound : std::nextafter(bound, toward_outside);
    }
    return out;
  };
  return {end("Min", range.min, range.min_open, -kInf),
          end("Max", range.max, range.max_open, kInf)};
}

// One Segment or Edit case per end and side of every row; `prefix` is
// stripped from the row's path to find the field under `descriptor`.
template <typename Request>
std::vector<HostileCase> RangeCases(absl::Span<const OptionRange> rows, const std::string& prefix,
                                    const google::protobuf::Descriptor* descriptor,
                                    std::function<Request()> base,
                                    std::function<google::protobuf::Message*(Request*)> options_of,
                                    const std::set<Code>& inside_codes) {
  const std::vector<OptionField> fields = testing::OptionFieldsOf(descriptor);
  std::vector<HostileCase> cases;
  for (const OptionRange& row : rows) {
    const std::string path = std::string(row.field).substr(prefix.size());
    const OptionField* field = FieldAt(fields, path);
    if (field == nullptr) {
      ADD_FAILURE() << "range row " << row.field << " names no field of " << descriptor->name();
      continue;
    }
    for (const RangeEnd& end : EndsOf(row)) {
      for (bool inside : {true, false}) {
        const double value = inside ? end.inside : end.outside;
        // Bools and int32 ends at the type's limit have no value outside.
        if (!inside && field->field->cpp_type() ==
                           google::protobuf::FieldDescriptor::CPPTYPE_BOOL) {
          continue;
        }
        if (!inside && row.integer &&
            (value < std::numeric_limits<int32_t>::min() ||
             value > std::numeric_limits<int32_t>::max())) {
          continue;
        }
        HostileCase c;
        c.name = TestName(absl::StrCat(row.field, "_", end.name, inside ? "_Inside" : "_Outside"));
        auto build = [base, options_of, field = *field, value] {
          Request request = base();
          testing::SetOptionField(options_of(&request), field, value);
          return request;
        };
        if constexpr (std::is_same_v<Request, v1::SegmentRequest>) {
          c.segment = build;
        } else {
          c.edit = build;
          c.bound = kEditAnswerBound;
        }
        c.expected = inside ? inside_codes : Refused();
        if (!inside) c.names = row.field;
        cases.push_back(std::move(c));
      }
    }
  }
  return cases;
}

std::vector<HostileCase> SegmentRangeCases() {
  std::vector<HostileCase> cases = RangeCases<v1::SegmentRequest>(
      SegmentOptionRanges(), "", v1::SegmentOptions::descriptor(),
      [] { return RawRequest(BlendBox()); },
      [](v1::SegmentRequest* r) -> google::protobuf::Message* { return r->mutable_options(); },
      {Code::kOk});
  return cases;
}

std::vector<HostileCase> EditRangeCases() {
  std::vector<HostileCase> cases = RangeCases<v1::EditRequest>(
      EditOptionRanges(), "edit_options.", v1::EditOptions::descriptor(),
      [] { return SetRadiusOnBlendBox(); },
      [](v1::EditRequest* r) -> google::protobuf::Message* { return r->mutable_edit_options(); },
      // An edit at an accepted setting may still be one that cannot be made.
      {Code::kOk, Code::kFailedPrecondition});
  return cases;
}

INSTANTIATE_TEST_SUITE_P(SegmentOptionRange, HostileTest,
                         ::testing::ValuesIn(SegmentRangeCases()), CaseName);
INSTANTIATE_TEST_SUITE_P(EditOptionRange, HostileTest, ::testing::ValuesIn(EditRangeCases()),
                         CaseName);

}  // namespace
}  // namespace blendseg::server::hostile
