// Tests of the progress display and the patch palette.
#include "progress.h"

#include <set>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "segmentation_ply.h"

namespace blendseg::client {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

v1::Progress P(v1::Stage stage, double fraction, double elapsed_ms, const std::string& msg = "") {
  v1::Progress p;
  p.set_stage(stage);
  p.set_fraction(fraction);
  p.set_elapsed_ms(elapsed_ms);
  p.set_message(msg);
  return p;
}

TEST(ProgressDisplayTest, RenderBarHasFixedLayout) {
  EXPECT_EQ(ProgressDisplay::RenderBar("curvature", 0.5, 1.2, ""),
            "curvature            [##########----------]  50%  1.2 s");
  EXPECT_EQ(ProgressDisplay::RenderBar("decode", 1.0, 0.04, "done"),
            "decode               [####################] 100%  0.0 s  done");
  // Out-of-range fractions are clamped.
  EXPECT_EQ(ProgressDisplay::RenderBar("x", 7, 0, ""), "x                    [####################] 100%  0.0 s");
  EXPECT_EQ(ProgressDisplay::RenderBar("x", -1, 0, ""), "x                    [--------------------]   0%  0.0 s");
}

TEST(ProgressDisplayTest, PlainOutputHasOneLinePerStageStartAndFinish) {
  std::ostringstream out;
  {
    ProgressDisplay d(out, /*interactive=*/false);
    d.OnProgress(P(v1::STAGE_DECODE, 0, 0));
    d.OnProgress(P(v1::STAGE_DECODE, 1, 12));
    d.OnProgress(P(v1::STAGE_CURVATURE, 0, 12));
    d.OnProgress(P(v1::STAGE_CURVATURE, 0.5, 500, "half"));
    d.OnProgress(P(v1::STAGE_CURVATURE, 1, 1246));
    d.Finish();
  }
  EXPECT_EQ(out.str(),
            "stage decode started\n"
            "stage decode finished in 0.012 s\n"
            "stage curvature started\n"
            "stage curvature finished in 1.234 s\n");
}

TEST(ProgressDisplayTest, InteractiveOutputRedrawsInPlaceAndKeepsFinishedLines) {
  std::ostringstream out;
  {
    ProgressDisplay d(out, /*interactive=*/true);
    d.OnProgress(P(v1::STAGE_REPAIR, 0, 0));
    d.OnProgress(P(v1::STAGE_REPAIR, 0.5, 5));
    d.OnProgress(P(v1::STAGE_REPAIR, 1, 1500));
    d.Finish();
  }
  const std::string s = out.str();
  EXPECT_THAT(s, HasSubstr("\rrepair               [##########----------]  50%"));
  EXPECT_THAT(s, HasSubstr("\rrepair               [####################] 100%  1.5 s\033[K\n"));
  EXPECT_THAT(s, Not(HasSubstr("started")));
}

TEST(ProgressDisplayTest, UnfinishedStageLineIsClosedByTheNextStageAndByFinish) {
  std::ostringstream out;
  ProgressDisplay d(out, /*interactive=*/true);
  d.OnProgress(P(v1::STAGE_FITTING, 0.3, 0));
  d.OnProgress(P(v1::STAGE_BLEND_FITTING, 0.1, 10));
  d.Finish();
  d.Finish();  // idempotent
  d.OnProgress(P(v1::STAGE_ENCODE, 0.1, 20));  // ignored after Finish
  const std::string s = out.str();
  EXPECT_THAT(s, HasSubstr("fitting              [######--------------]  30%"));
  EXPECT_THAT(s, HasSubstr("blend_fitting        [##------------------]  10%"));
  EXPECT_THAT(s, Not(HasSubstr("encode")));
  EXPECT_EQ(s.back(), '\n');
  EXPECT_EQ(std::count(s.begin(), s.end(), '\n'), 2);
}

TEST(PatchColorTest, IsDeterministicAndSpreadsNeighbouringIds) {
  std::set<std::array<uint8_t, 3>> distinct;
  for (uint32_t id = 0; id < 64; ++id) {
    EXPECT_EQ(PatchColor(id), PatchColor(id));
    distinct.insert(PatchColor(id));
  }
  EXPECT_EQ(distinct.size(), 64u);
  // Consecutive ids differ clearly (sum of channel differences).
  for (uint32_t id = 0; id < 63; ++id) {
    const auto a = PatchColor(id), b = PatchColor(id + 1);
    const int diff = std::abs(a[0] - b[0]) + std::abs(a[1] - b[1]) + std::abs(a[2] - b[2]);
    EXPECT_GT(diff, 60) << id;
  }
}

}  // namespace
}  // namespace blendseg::client
