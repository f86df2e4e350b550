// Small, dependency-free SVG charts for reports: grouped bars (a value per category and series)
// and lines (y against x per series). Missing values (NaN) are left out. The output is a
// complete SVG document (UTF-8, 720 x 400 user units), deterministic for the same input.
#ifndef MIXMATCH_MODEL_EVAL_SVG_CHART_H_
#define MIXMATCH_MODEL_EVAL_SVG_CHART_H_

#include <string>
#include <vector>

namespace mixmatch::eval {

struct BarSeries {
  std::string name;
  std::vector<double> values;  // one per category; NaN = no bar
};

struct LineSeries {
  std::string name;
  std::vector<double> x, y;  // same size; points with a NaN are skipped
};

// REQUIRES: every series has categories.size() values.
std::string GroupedBarChartSvg(const std::string& title, const std::string& y_label,
                               const std::vector<std::string>& categories,
                               const std::vector<BarSeries>& series);

std::string LineChartSvg(const std::string& title, const std::string& x_label,
                         const std::string& y_label, const std::vector<LineSeries>& series);

// Points (x[i], y[i]) coloured by group[i] (an index into group_names), equal axis scales.
// REQUIRES: x, y and group have the same size; groups in [0, group_names.size()).
std::string ScatterChartSvg(const std::string& title, const std::vector<double>& x,
                            const std::vector<double>& y, const std::vector<int>& group,
                            const std::vector<std::string>& group_names);

// Escapes &, <, >, " for SVG text and attributes.
std::string SvgEscape(const std::string& text);

}  // namespace mixmatch::eval

#endif  // MIXMATCH_MODEL_EVAL_SVG_CHART_H_
