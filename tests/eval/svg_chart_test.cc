#include "model/eval/svg_chart.h"

#include <cmath>
#include <limits>

#include "gtest/gtest.h"

namespace mixmatch::eval {
namespace {

int Count(const std::string& s, const std::string& what) {
  int n = 0;
  for (size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
  return n;
}

TEST(SvgChart, GroupedBarsOnePerFiniteValue) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::string svg = GroupedBarChartSvg("AFD <per class>", "AFD", {"kick", "push"},
                                             {{"paper", {0.5, 0.43}}, {"ours", {0.6, nan}}});
  EXPECT_EQ(svg.rfind("<svg", 0), 0u);
  EXPECT_NE(svg.find("</svg>"), std::string::npos);
  EXPECT_EQ(Count(svg, "<rect x="), 3 + 2);  // 3 bars + 2 legend swatches
  EXPECT_NE(svg.find("AFD &lt;per class&gt;"), std::string::npos);
  EXPECT_EQ(svg.find("AFD <per"), std::string::npos);
  EXPECT_EQ(svg, GroupedBarChartSvg("AFD <per class>", "AFD", {"kick", "push"},
                                    {{"paper", {0.5, 0.43}}, {"ours", {0.6, nan}}}));
}

TEST(SvgChart, LinesSkipMissingPoints) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::string svg =
      LineChartSvg("curves", "epoch", "AFD", {{"a", {10, 20, 30}, {0.5, nan, 0.4}}, {"b", {}, {}}});
  EXPECT_EQ(Count(svg, "<polyline"), 2);
  const size_t p = svg.find("points=\"");
  ASSERT_NE(p, std::string::npos);
  const std::string pts = svg.substr(p + 8, svg.find('"', p + 8) - p - 8);
  EXPECT_EQ(Count(pts, ","), 2);  // two finite points
}

TEST(SvgChart, ScatterOneCirclePerFinitePoint) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::string svg =
      ScatterChartSvg("t-SNE", {0, 1, nan, 3}, {0, 2, 1, -1}, {0, 1, 1, 0}, {"kick", "push"});
  EXPECT_EQ(Count(svg, "<circle"), 3);
  EXPECT_EQ(Count(svg, "<title>push</title>"), 1);
}

}  // namespace
}  // namespace mixmatch::eval
