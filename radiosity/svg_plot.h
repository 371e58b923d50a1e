// Log-log line plots as SVG (the bench's error-against-time curves, the
// scaling study's time against workers): decade grid, labels, a legend.
#pragma once

#include <algorithm>
#include <cmath>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

namespace rad {

class LogLogPlot {
 public:
  // The data's range; the axes run over whole decades around it.
  LogLogPlot(double x_lo, double x_hi, double y_lo, double y_hi)
      : x0_(std::floor(std::log10(x_lo))),
        x1_(std::ceil(std::log10(x_hi * 1.01))),
        y0_(std::floor(std::log10(y_lo))),
        y1_(std::ceil(std::log10(y_hi * 1.01))) {}

  double x(double v) const {
    return kLeft + (std::log10(v) - x0_) / std::max(x1_ - x0_, 1.0) * (kWidth - kLeft - kRight);
  }
  double y(double v) const {
    return kHeight - kBottom -
           (std::log10(v) - y0_) / std::max(y1_ - y0_, 1.0) * (kHeight - kTop - kBottom);
  }

  // The header, the title, the decade grid and the axis labels.
  void begin(std::ostream& out, const std::string& title, const std::string& x_label,
             const std::string& y_label) const {
    out << "<svg xmlns='http://www.w3.org/2000/svg' width='" << kWidth << "' height='" << kHeight
        << "' font-family='sans-serif' font-size='12'>\n<rect width='100%' height='100%' "
           "fill='white'/>\n";
    out << "<text x='" << kLeft << "' y='24' font-size='15'>" << title << "</text>\n";
    for (double d = x0_; d <= x1_; ++d) {
      out << "<line x1='" << x(std::pow(10, d)) << "' y1='" << kTop << "' x2='"
          << x(std::pow(10, d)) << "' y2='" << kHeight - kBottom << "' stroke='#ddd'/><text x='"
          << x(std::pow(10, d)) - 10 << "' y='" << kHeight - kBottom + 18 << "'>1e" << d
          << "</text>\n";
    }
    for (double d = y0_; d <= y1_; ++d) {
      out << "<line x1='" << kLeft << "' y1='" << y(std::pow(10, d)) << "' x2='" << kWidth - kRight
          << "' y2='" << y(std::pow(10, d)) << "' stroke='#ddd'/><text x='" << kLeft - 40 << "' y='"
          << y(std::pow(10, d)) + 4 << "'>1e" << d << "</text>\n";
    }
    out << "<text x='" << (kLeft + kWidth - kRight) / 2 - 60 << "' y='" << kHeight - 15 << "'>"
        << x_label << "</text>\n";
    out << "<text x='16' y='" << (kTop + kHeight - kBottom) / 2 + 60
        << "' transform='rotate(-90 16 " << (kTop + kHeight - kBottom) / 2 + 60 << ")'>" << y_label
        << "</text>\n";
  }
  // A dashed horizontal line at y = v with a label at the right.
  void level(std::ostream& out, double v, const std::string& label) const {
    out << "<line x1='" << kLeft << "' y1='" << y(v) << "' x2='" << kWidth - kRight << "' y2='"
        << y(v) << "' stroke='#999' stroke-dasharray='4 3'/><text x='" << kWidth - kRight + 8
        << "' y='" << y(v) + 4 << "'>" << label << "</text>\n";
  }
  // Series `index` (its colour and legend row): a line through the
  // points where asked, and a dot at each.
  void series(std::ostream& out, std::size_t index, const std::string& legend,
              const std::vector<std::pair<double, double>>& points, bool line = true) const {
    const char* colour = colour_of(index);
    if (line) {
      out << "<polyline fill='none' stroke='" << colour << "' stroke-width='2' points='";
      for (const auto& [px, py] : points) out << x(px) << ',' << y(py) << ' ';
      out << "'/>\n";
    }
    for (const auto& [px, py] : points)
      out << "<circle cx='" << x(px) << "' cy='" << y(py) << "' r='3.5' fill='" << colour
          << "'/>\n";
    if (!legend.empty())
      out << "<text x='" << kWidth - kRight + 8 << "' y='" << kTop + 20 + 18 * index << "' fill='"
          << colour << "'>" << legend << "</text>\n";
  }
  static const char* colour_of(std::size_t index) {
    static const char* colours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd",
                                    "#ff7f0e", "#8c564b", "#17becf"};
    return colours[index % 7];
  }

 private:
  static constexpr double kWidth = 720, kHeight = 480, kLeft = 80, kRight = 200, kTop = 40,
                          kBottom = 60;
  double x0_, x1_, y0_, y1_;
};

}  // namespace rad
