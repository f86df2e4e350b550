#include "model/eval/svg_chart.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace mixmatch::eval {
namespace {

constexpr double kWidth = 720, kHeight = 400;
constexpr double kLeft = 70, kRight = 170, kTop = 40, kBottom = 60;  // margins
constexpr const char* kColours[] = {"#4e79a7", "#f28e2b", "#e15759", "#76b7b2", "#59a14f",
                                    "#edc948", "#b07aa1", "#ff9da7", "#9c755f", "#bab0ac"};

const char* Colour(size_t i) { return kColours[i % (sizeof(kColours) / sizeof(kColours[0]))]; }

// A "nice" axis step for the range [0, hi] with about `ticks` ticks.
double NiceStep(double span, int ticks) {
  if (!(span > 0)) return 1;
  const double raw = span / ticks;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 2.5, 5.0, 10.0}) {
    if (raw <= m * mag) return m * mag;
  }
  return 10 * mag;
}

std::string Header(const std::string& title) {
  return absl::StrFormat(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%g\" height=\"%g\" viewBox=\"0 0 %g "
      "%g\" font-family=\"sans-serif\" font-size=\"12\">\n"
      "<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n"
      "<text x=\"%g\" y=\"22\" font-size=\"15\" text-anchor=\"middle\">%s</text>\n",
      kWidth, kHeight, kWidth, kHeight, (kLeft + kWidth - kRight) / 2, SvgEscape(title));
}

// Y axis with grid lines from lo to hi; returns the mapping y(value).
struct YAxis {
  double lo, hi;
  double Map(double v) const {
    const double h = kHeight - kTop - kBottom;
    return kTop + h * (1 - (v - lo) / (hi - lo));
  }
};

std::string DrawYAxis(const YAxis& a, const std::string& label) {
  std::string s;
  const double step = NiceStep(a.hi - a.lo, 5);
  for (double v = a.lo; v <= a.hi + step * 1e-6; v += step) {
    const double y = a.Map(v);
    absl::StrAppendFormat(&s,
                          "<line x1=\"%g\" y1=\"%.1f\" x2=\"%g\" y2=\"%.1f\" stroke=\"#ddd\"/>\n"
                          "<text x=\"%g\" y=\"%.1f\" text-anchor=\"end\">%g</text>\n",
                          kLeft, y, kWidth - kRight, y, kLeft - 6, y + 4, v);
  }
  absl::StrAppendFormat(&s,
                        "<text transform=\"translate(18 %g) rotate(-90)\" "
                        "text-anchor=\"middle\">%s</text>\n",
                        (kTop + kHeight - kBottom) / 2, SvgEscape(label));
  return s;
}

std::string Legend(const std::vector<std::string>& names) {
  std::string s;
  for (size_t i = 0; i < names.size(); ++i) {
    const double y = kTop + 18 * i;
    absl::StrAppendFormat(&s,
                          "<rect x=\"%g\" y=\"%g\" width=\"12\" height=\"12\" fill=\"%s\"/>\n"
                          "<text x=\"%g\" y=\"%g\">%s</text>\n",
                          kWidth - kRight + 12, y, Colour(i), kWidth - kRight + 30, y + 10,
                          SvgEscape(names[i]));
  }
  return s;
}

}  // namespace

std::string SvgEscape(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string GroupedBarChartSvg(const std::string& title, const std::string& y_label,
                               const std::vector<std::string>& categories,
                               const std::vector<BarSeries>& series) {
  double hi = 0;
  for (const BarSeries& b : series) {
    for (double v : b.values) {
      if (std::isfinite(v)) hi = std::max(hi, v);
    }
  }
  const double step = NiceStep(hi > 0 ? hi : 1, 5);
  const YAxis axis{0, std::max(step, std::ceil(hi / step) * step)};
  std::string s = Header(title) + DrawYAxis(axis, y_label);
  const double plot_w = kWidth - kLeft - kRight;
  const double group_w = categories.empty() ? plot_w : plot_w / categories.size();
  const double bar_w = group_w * 0.8 / std::max<size_t>(1, series.size());
  for (size_t c = 0; c < categories.size(); ++c) {
    const double x0 = kLeft + group_w * c + group_w * 0.1;
    for (size_t i = 0; i < series.size(); ++i) {
      const double v = series[i].values[c];
      if (!std::isfinite(v)) continue;
      const double y = axis.Map(v);
      absl::StrAppendFormat(&s,
                            "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" "
                            "fill=\"%s\"><title>%s %s: %.3f</title></rect>\n",
                            x0 + bar_w * i, y, bar_w, axis.Map(0) - y, Colour(i),
                            SvgEscape(series[i].name), SvgEscape(categories[c]), v);
    }
    absl::StrAppendFormat(&s, "<text x=\"%.1f\" y=\"%g\" text-anchor=\"middle\">%s</text>\n",
                          kLeft + group_w * (c + 0.5), kHeight - kBottom + 18,
                          SvgEscape(categories[c]));
  }
  absl::StrAppendFormat(&s, "<line x1=\"%g\" y1=\"%.1f\" x2=\"%g\" y2=\"%.1f\" stroke=\"#333\"/>\n",
                        kLeft, axis.Map(0), kWidth - kRight, axis.Map(0));
  std::vector<std::string> names;
  for (const BarSeries& b : series) names.push_back(b.name);
  return s + Legend(names) + "</svg>\n";
}

std::string LineChartSvg(const std::string& title, const std::string& x_label,
                         const std::string& y_label, const std::vector<LineSeries>& series) {
  double x_lo = std::numeric_limits<double>::infinity(), x_hi = -x_lo;
  double y_lo = x_lo, y_hi = -x_lo;
  for (const LineSeries& l : series) {
    for (size_t i = 0; i < l.x.size() && i < l.y.size(); ++i) {
      if (!std::isfinite(l.x[i]) || !std::isfinite(l.y[i])) continue;
      x_lo = std::min(x_lo, l.x[i]);
      x_hi = std::max(x_hi, l.x[i]);
      y_lo = std::min(y_lo, l.y[i]);
      y_hi = std::max(y_hi, l.y[i]);
    }
  }
  if (!std::isfinite(x_lo)) x_lo = 0, x_hi = 1, y_lo = 0, y_hi = 1;
  if (x_hi <= x_lo) x_hi = x_lo + 1;
  const double y_step =
      NiceStep(y_hi - std::min(0.0, y_lo) > 0 ? y_hi - std::min(0.0, y_lo) : 1, 5);
  const YAxis axis{std::min(0.0, std::floor(y_lo / y_step) * y_step),
                   std::max(y_step, std::ceil(y_hi / y_step) * y_step)};
  std::string s = Header(title) + DrawYAxis(axis, y_label);
  const double plot_w = kWidth - kLeft - kRight;
  auto map_x = [&](double x) { return kLeft + plot_w * (x - x_lo) / (x_hi - x_lo); };
  const double x_step = NiceStep(x_hi - x_lo, 6);
  for (double v = std::ceil(x_lo / x_step) * x_step; v <= x_hi + x_step * 1e-6; v += x_step) {
    absl::StrAppendFormat(&s, "<text x=\"%.1f\" y=\"%g\" text-anchor=\"middle\">%g</text>\n",
                          map_x(v), kHeight - kBottom + 18, v);
  }
  absl::StrAppendFormat(&s, "<text x=\"%g\" y=\"%g\" text-anchor=\"middle\">%s</text>\n",
                        kLeft + plot_w / 2, kHeight - 16, SvgEscape(x_label));
  for (size_t i = 0; i < series.size(); ++i) {
    std::string points;
    const LineSeries& l = series[i];
    for (size_t p = 0; p < l.x.size() && p < l.y.size(); ++p) {
      if (!std::isfinite(l.x[p]) || !std::isfinite(l.y[p])) continue;
      absl::StrAppendFormat(&points, "%.1f,%.1f ", map_x(l.x[p]), axis.Map(l.y[p]));
    }
    absl::StrAppendFormat(&s,
                          "<polyline fill=\"none\" stroke=\"%s\" stroke-width=\"2\" "
                          "points=\"%s\"><title>%s</title></polyline>\n",
                          Colour(i), points, SvgEscape(l.name));
  }
  std::vector<std::string> names;
  for (const LineSeries& l : series) names.push_back(l.name);
  return s + Legend(names) + "</svg>\n";
}

std::string ScatterChartSvg(const std::string& title, const std::vector<double>& x,
                            const std::vector<double>& y, const std::vector<int>& group,
                            const std::vector<std::string>& group_names) {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i])) continue;
    lo = std::min({lo, x[i], y[i]});
    hi = std::max({hi, x[i], y[i]});
  }
  if (!(hi > lo)) lo = -1, hi = 1;
  const double side = std::min(kWidth - kLeft - kRight, kHeight - kTop - kBottom);
  const double pad = (hi - lo) * 0.05;
  auto map = [&](double v) { return (v - lo + pad) / (hi - lo + 2 * pad) * side; };
  std::string s = Header(title);
  absl::StrAppendFormat(&s,
                        "<rect x=\"%g\" y=\"%g\" width=\"%g\" height=\"%g\" fill=\"none\" "
                        "stroke=\"#ccc\"/>\n",
                        kLeft, kTop, side, side);
  for (size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i])) continue;
    absl::StrAppendFormat(&s,
                          "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"3.5\" fill=\"%s\" "
                          "fill-opacity=\"0.8\"><title>%s</title></circle>\n",
                          kLeft + map(x[i]), kTop + side - map(y[i]), Colour(group[i]),
                          SvgEscape(group_names[group[i]]));
  }
  return s + Legend(group_names) + "</svg>\n";
}

}  // namespace mixmatch::eval
