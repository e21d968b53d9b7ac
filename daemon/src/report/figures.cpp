#include "report/figures.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <sstream>
#include <utility>
#include <vector>

#include "common/atomic_file.hpp"
#include "common/text_format.hpp"
#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {
namespace {

using Points = std::vector<std::array<double, 2>>;

constexpr double kWidth = 760.0;
constexpr double kHeight = 440.0;
constexpr double kLeft = 70.0;
constexpr double kRight = 170.0;  // room for the legend
constexpr double kTop = 40.0;
constexpr double kBottom = 55.0;

struct Range {
  double lo;
  double hi;
};

/// Round tick positions: steps of 1, 2 or 5 × 10^k, about six of them.
std::vector<double> ticks(Range r) {
  const double raw = (r.hi - r.lo) / 6.0;
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  double step = magnitude;
  for (const double m : {2.0, 5.0, 10.0}) {
    if (step < raw) {
      step = m * magnitude;
    }
  }
  std::vector<double> out;
  const auto first = static_cast<long>(std::ceil(r.lo / step - 1e-9));
  const auto last = static_cast<long>(std::floor(r.hi / step + 1e-9));
  for (long k = first; k <= last; ++k) {
    out.push_back(static_cast<double>(k) * step);
  }
  return out;
}

std::string escape(const std::string& text) {
  std::string out;
  for (const char c : text) {
    switch (c) {
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':  // attributes are in single quotes
        out += "&apos;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string px(double value) { return fixed(value, 1); }

/// The colour `f` of the way from `from` to `to` (RGB, 0-255), as "rgb(r,g,b)".
std::string mix(const std::array<double, 3>& from, const std::array<double, 3>& to, double f) {
  std::ostringstream out;
  out << "rgb(";
  for (std::size_t c = 0; c < 3; ++c) {
    out << (c > 0 ? "," : "") << std::lround(from[c] + f * (to[c] - from[c]));
  }
  out << ")";
  return out.str();
}

/// A share in [0, 1] as a colour of a sequential ramp (dark blue → green → yellow, after
/// viridis), so low and high Q read apart in print and for most colour-blind readers.
std::string ramp(double share) {
  static constexpr std::array<std::array<double, 3>, 5> kStops{
      {{68, 1, 84}, {59, 82, 139}, {33, 145, 140}, {94, 201, 98}, {253, 231, 37}}};
  const double x = std::clamp(share, 0.0, 1.0) * (kStops.size() - 1);
  const auto i = std::min<std::size_t>(static_cast<std::size_t>(x), kStops.size() - 2);
  return mix(kStops[i], kStops[i + 1], x - static_cast<double>(i));
}

/// A signed share in [−1, 1] as a colour of a diverging ramp (blue → white → red), for a signed
/// quantity such as a beam angle: level is white, the two tilts read apart.
std::string diverging(double signed_share) {
  const double x = std::clamp(signed_share, -1.0, 1.0);
  static constexpr std::array<double, 3> kBlue{33, 102, 172};
  static constexpr std::array<double, 3> kWhite{247, 247, 247};
  static constexpr std::array<double, 3> kRed{178, 24, 43};
  return mix(kWhite, x < 0.0 ? kBlue : kRed, std::abs(x));
}

/// " (preset paper, seed 7)": every figure names what made it.
std::string made_by(const ExperimentResult& result, const std::string& preset) {
  return " (preset " + preset + ", seed " + std::to_string(result.config.run.seed) + ")";
}

/// One chart: a plot area with axes, ticks and grid, lines, bands and cells, and a legend.
class Chart {
 public:
  Chart(std::string title, std::string x_label, std::string y_label, Range x, Range y)
      : title_(std::move(title)),
        x_label_(std::move(x_label)),
        y_label_(std::move(y_label)),
        x_(x),
        y_(y) {}

  [[nodiscard]] double to_px(double x) const {
    return kLeft + (x - x_.lo) / (x_.hi - x_.lo) * (kWidth - kLeft - kRight);
  }
  [[nodiscard]] double to_py(double y) const {
    return kHeight - kBottom - (y - y_.lo) / (y_.hi - y_.lo) * (kHeight - kTop - kBottom);
  }

  /// A horizontal band across the plot (the goal state).
  void band(double lo, double hi, const std::string& label) {
    body_ << "<rect class='band' x='" << px(to_px(x_.lo)) << "' y='" << px(to_py(hi)) << "' width='"
          << px(to_px(x_.hi) - to_px(x_.lo)) << "' height='" << px(to_py(lo) - to_py(hi))
          << "'/>\n";
    legend_.emplace_back("band-key", label);
  }
  void hline(double y, const std::string& cls, const std::string& label) {
    body_ << "<line class='" << cls << "' x1='" << px(to_px(x_.lo)) << "' x2='" << px(to_px(x_.hi))
          << "' y1='" << px(to_py(y)) << "' y2='" << px(to_py(y)) << "'/>\n";
    legend_.emplace_back(cls, label);
  }
  /// A series; data-points says how many, data-label which.
  void line(const Points& points, const std::string& cls, const std::string& label) {
    body_ << "<polyline class='series " << cls << "' data-label='" << escape(label)
          << "' data-points='" << points.size() << "' points='";
    for (const auto& [x, y] : points) {
      body_ << px(to_px(std::clamp(x, x_.lo, x_.hi))) << ','
            << px(to_py(std::clamp(y, y_.lo, y_.hi))) << ' ';
    }
    body_ << "'/>\n";
    legend_.emplace_back("series " + cls, label);
  }
  /// A heat-map cell over [x0, x1] × [y0, y1]; `fill` empty: the unvisited class.
  void cell(std::array<double, 4> box, const std::string& fill, const std::string& attributes,
            const std::string& tooltip) {
    body_ << "<rect class='" << (fill.empty() ? "cell unvisited" : "cell") << "' " << attributes
          << " x='" << px(to_px(box[0])) << "' y='" << px(to_py(box[3])) << "' width='"
          << px(to_px(box[1]) - to_px(box[0])) << "' height='" << px(to_py(box[2]) - to_py(box[3]))
          << "'" << (fill.empty() ? "" : " fill='" + fill + "'") << "><title>" << escape(tooltip)
          << "</title></rect>\n";
  }
  /// The colour scale of a heat map, low to high, in the legend's place; `signed_scale`: the
  /// diverging palette (a signed quantity), else the sequential one.
  void scale(const std::string& low, const std::string& high, bool signed_scale = false) {
    scale_ = {low, high};
    signed_scale_ = signed_scale;
  }

  [[nodiscard]] std::string finish(const std::string& css) const {
    std::ostringstream svg;
    svg << "<?xml version='1.0' encoding='UTF-8'?>\n"
        << "<svg xmlns='http://www.w3.org/2000/svg' class='figure' width='" << kWidth
        << "' height='" << kHeight << "' viewBox='0 0 " << kWidth << ' ' << kHeight << "'>\n"
        << "<style>\n"
        << css << "</style>\n"
        << "<rect class='background' width='100%' height='100%'/>\n"
        << "<text class='title' x='" << kLeft << "' y='24'>" << escape(title_) << "</text>\n";
    axes(svg);
    svg << body_.str();
    legend(svg);
    svg << "</svg>\n";
    return svg.str();
  }

 private:
  void axes(std::ostream& svg) const {
    const double x0 = to_px(x_.lo);
    const double x1 = to_px(x_.hi);
    const double y0 = to_py(y_.lo);
    const double y1 = to_py(y_.hi);
    for (const double t : ticks(x_)) {
      svg << "<line class='grid' x1='" << px(to_px(t)) << "' x2='" << px(to_px(t)) << "' y1='"
          << px(y0) << "' y2='" << px(y1) << "'/>"
          << "<text class='tick' text-anchor='middle' x='" << px(to_px(t)) << "' y='" << px(y0 + 16)
          << "'>" << shortest(t) << "</text>\n";
    }
    for (const double t : ticks(y_)) {
      svg << "<line class='grid' x1='" << px(x0) << "' x2='" << px(x1) << "' y1='" << px(to_py(t))
          << "' y2='" << px(to_py(t)) << "'/>"
          << "<text class='tick' text-anchor='end' x='" << px(x0 - 6) << "' y='" << px(to_py(t) + 4)
          << "'>" << shortest(t) << "</text>\n";
    }
    svg << "<rect class='axis' x='" << px(x0) << "' y='" << px(y1) << "' width='" << px(x1 - x0)
        << "' height='" << px(y0 - y1) << "'/>\n"
        << "<text class='label' text-anchor='middle' x='" << px(0.5 * (x0 + x1)) << "' y='"
        << px(kHeight - 14) << "'>" << escape(x_label_) << "</text>\n"
        << "<text class='label' text-anchor='middle' transform='translate(18 "
        << px(0.5 * (y0 + y1)) << ") rotate(-90)'>" << escape(y_label_) << "</text>\n";
  }

  void legend(std::ostream& svg) const {
    const double x = kWidth - kRight + 14;
    double y = kTop + 8;
    if (scale_) {
      for (int i = 0; i < 5; ++i) {
        svg << "<rect class='legend-swatch' x='" << px(x) << "' y='" << px(y + 14.0 * i)
            << "' width='14' height='14' fill='"
            << (signed_scale_ ? diverging(1.0 - i / 2.0) : ramp(1.0 - i / 4.0)) << "'/>\n";
      }
      svg << "<text class='legend' x='" << px(x + 20) << "' y='" << px(y + 11) << "'>"
          << escape(scale_->second) << "</text>\n"
          << "<text class='legend' x='" << px(x + 20) << "' y='" << px(y + 67) << "'>"
          << escape(scale_->first) << "</text>\n";
      y += 90;
    }
    for (const auto& [cls, label] : legend_) {
      svg << "<line class='" << cls << "' x1='" << px(x) << "' x2='" << px(x + 24) << "' y1='"
          << px(y) << "' y2='" << px(y) << "'/>"
          << "<text class='legend' x='" << px(x + 30) << "' y='" << px(y + 4) << "'>"
          << escape(label) << "</text>\n";
      y += 18;
    }
  }

  std::string title_;
  std::string x_label_;
  std::string y_label_;
  Range x_;
  Range y_;
  std::ostringstream body_;
  std::vector<std::pair<std::string, std::string>> legend_;
  std::optional<std::pair<std::string, std::string>> scale_;
  bool signed_scale_ = false;
};

/// Fig. 5: the ball in four trials (the first, two between, the last).
std::string fig5(const ExperimentResult& result, const std::string& preset,
                 const std::string& css) {
  // The paper's Fig. 5 shows trials 1, 10 and 15; the last trial is added, what learning ended
  // with. Fewer trials: those of them that exist.
  const auto n = result.trials.size();
  std::vector<std::size_t> chosen;
  for (const std::size_t i : {std::size_t{0}, std::size_t{9}, std::size_t{14}, n - 1}) {
    if (n > 0 && i < n && (chosen.empty() || chosen.back() < i)) {
      chosen.push_back(i);
    }
  }
  std::size_t longest = 1;
  for (const std::size_t i : chosen) {
    longest = std::max(longest, result.trials[i].trajectory.size());
  }
  const double length_cm = result.config.plant.beam_length_m * kCmPerM;
  const double period_s = result.config.learn.period_s;
  Chart chart("Fig. 5: trials 1, 10, 15 (the paper's) and the last" + made_by(result, preset),
              "time in the trial, s (one iteration = " + fixed(period_s, 4) + " s)",
              "ball position, cm", {0.0, static_cast<double>(longest - 1) * period_s},
              {0.0, length_cm});
  chart.band(result.goal_lo_m * kCmPerM, result.goal_hi_m * kCmPerM, "goal state");
  for (std::size_t k = 0; k < chosen.size(); ++k) {
    const TrialRecord& trial = result.trials[chosen[k]];
    Points points;
    points.reserve(trial.trajectory.size());
    for (std::size_t i = 0; i < trial.trajectory.size(); ++i) {
      points.push_back(
          {static_cast<double>(i) * period_s, trial.trajectory[i].position_m * kCmPerM});
    }
    chart.line(points, "s" + std::to_string(k),
               "trial " + std::to_string(trial.index + 1) + " (" +
                   std::string(kTrialEndNames[static_cast<std::size_t>(trial.ended)]) + ")");
  }
  return chart.finish(css);
}

/// The greedy (visited) maximum of each state's Q row; NaN for a state never visited.
double max_visited_q(const ExperimentResult& result, Eigen::Index s) {
  double best = std::numeric_limits<double>::quiet_NaN();
  for (Eigen::Index a = 0; a < result.q.cols(); ++a) {
    if (result.visits(s, a) > 0 && !(result.q(s, a) <= best)) {
      best = result.q(s, a);
    }
  }
  return best;
}

/// Fig. 6: Q per (state, action) on the paper's position-only states; max Q per (position,
/// velocity) when the state has velocity. Unvisited cells are grey, not a value.
std::string fig6(const ExperimentResult& result, const std::string& preset,
                 const std::string& css) {
  const auto& angles = result.action_angles_rad;
  const double length_cm = result.config.plant.beam_length_m * kCmPerM;
  const int v_levels = result.config.learn.velocity_levels;
  std::vector<double> seen;
  for (Eigen::Index s = 0; s < result.q.rows(); ++s) {
    for (Eigen::Index a = 0; a < result.q.cols(); ++a) {
      if (result.visits(s, a) > 0) {
        seen.push_back(result.q(s, a));
      }
    }
  }
  // The colour scale's ends are the data's extremes, as its labels say.
  Range values{0.0, 1.0};
  if (!seen.empty()) {
    const auto [lo, hi] = std::minmax_element(seen.begin(), seen.end());
    values = {*lo, *hi > *lo ? *hi : *lo + 1.0};
  }
  const auto share = [&](double q) { return (q - values.lo) / (values.hi - values.lo); };
  if (v_levels > 1) {
    const double v_cm = result.config.learn.velocity_limit_m_s * kCmPerM;
    const Grid1D velocity = velocity_grid(result.config.learn);
    Chart chart(
        "Fig. 6: max Q over the actions, per position and velocity" + made_by(result, preset),
        "ball velocity, cm/s", "ball position, cm", {-v_cm, v_cm}, {0.0, length_cm});
    for (Eigen::Index s = 0; s < result.q.rows(); ++s) {
      const auto p = static_cast<std::size_t>(s / v_levels);
      const int v = static_cast<int>(s % v_levels);
      const double best = max_visited_q(result, s);
      chart.cell({velocity.edge(v) * kCmPerM, velocity.edge(v + 1) * kCmPerM,
                  result.state_edges_m[p] * kCmPerM, result.state_edges_m[p + 1] * kCmPerM},
                 std::isnan(best) ? "" : ramp(share(best)),
                 "data-state='" + std::to_string(s) + "'",
                 "state " + std::to_string(s) + ": " +
                     (std::isnan(best) ? "never visited" : "max Q " + fixed(best, 0)));
    }
    chart.scale("Q " + fixed(values.lo, 0), "Q " + fixed(values.hi, 0));
    return chart.finish(css);
  }
  const double step_deg =
      angles.size() > 1 ? (angles[1] - angles[0]) * kDegPerRad : 1.0;  // uniform actions
  Chart chart(
      "Fig. 6: Q; outlined: the greedy action (eq. 9)" + made_by(result, preset),
      "beam angle (action), deg", "ball position, cm",
      {angles.front() * kDegPerRad - 0.5 * step_deg, angles.back() * kDegPerRad + 0.5 * step_deg},
      {0.0, length_cm});
  for (Eigen::Index s = 0; s < result.q.rows(); ++s) {
    const auto p = static_cast<std::size_t>(s);
    for (Eigen::Index a = 0; a < result.q.cols(); ++a) {
      const double deg = angles[static_cast<std::size_t>(a)] * kDegPerRad;
      const bool visited = result.visits(s, a) > 0;
      const bool greedy = p < result.policy.action.size() && result.policy.action[p] == a;
      chart.cell({deg - 0.5 * step_deg, deg + 0.5 * step_deg, result.state_edges_m[p] * kCmPerM,
                  result.state_edges_m[p + 1] * kCmPerM},
                 visited ? ramp(share(result.q(s, a))) : "",
                 "data-state='" + std::to_string(s) + "' data-action='" + std::to_string(a) +
                     "' data-visits='" + std::to_string(result.visits(s, a)) + "'" +
                     (greedy ? " data-greedy='1' style='stroke:#000;stroke-width:2.5'" : ""),
                 visited ? "Q " + fixed(result.q(s, a), 0) + " (" +
                               std::to_string(result.visits(s, a)) + " visits)"
                         : "never tried");
    }
  }
  chart.scale("Q " + fixed(values.lo, 0), "Q " + fixed(values.hi, 0));
  return chart.finish(css);
}

/// The tabular policy as steps over the position, at the velocity bin holding 0 (all of a
/// position-only state space); unvisited states hold the beam level.
Points policy_steps(const ExperimentResult& result) {
  const int v_levels = result.config.learn.velocity_levels;
  const int v_rest = v_levels / 2;  // the bin holding 0 (odd counts) or just above it
  Points points;
  const auto p_levels = result.state_edges_m.size() - 1;
  points.reserve(2 * p_levels);
  for (std::size_t p = 0; p < p_levels; ++p) {
    const auto s = p * static_cast<std::size_t>(v_levels) + static_cast<std::size_t>(v_rest);
    const double deg = result.policy.action[s] >= 0 ? result.policy.angle_rad[s] * kDegPerRad : 0.0;
    points.push_back({result.state_edges_m[p] * kCmPerM, deg});
    points.push_back({result.state_edges_m[p + 1] * kCmPerM, deg});
  }
  return points;
}

/// The largest action angle, deg: the policy's colour scale and the angle axis.
double action_limit_deg(const ExperimentResult& result) {
  double limit = 1e-9;
  for (const double a : result.action_angles_rad) {
    limit = std::max(limit, std::abs(a) * kDegPerRad);
  }
  return limit;
}

std::string fig7(const ExperimentResult& result, const std::string& preset,
                 const std::string& css) {
  const double length_cm = result.config.plant.beam_length_m * kCmPerM;
  const double limit_deg = action_limit_deg(result);
  const int v_levels = result.config.learn.velocity_levels;
  if (v_levels > 1) {
    const double v_cm = result.config.learn.velocity_limit_m_s * kCmPerM;
    const Grid1D velocity = velocity_grid(result.config.learn);
    Chart chart(
        "Fig. 7: the policy extracted, eq. (9): beam angle per state" + made_by(result, preset),
        "ball velocity, cm/s", "ball position, cm", {-v_cm, v_cm}, {0.0, length_cm});
    for (std::size_t s = 0; s < result.policy.action.size(); ++s) {
      const auto p = s / static_cast<std::size_t>(v_levels);
      const int v = static_cast<int>(s % static_cast<std::size_t>(v_levels));
      const bool visited = result.policy.action[s] >= 0;
      const double deg = result.policy.angle_rad[s] * kDegPerRad;
      chart.cell({velocity.edge(v) * kCmPerM, velocity.edge(v + 1) * kCmPerM,
                  result.state_edges_m[p] * kCmPerM, result.state_edges_m[p + 1] * kCmPerM},
                 visited ? diverging(deg / limit_deg) : "",
                 "data-state='" + std::to_string(s) + "'",
                 visited ? fixed(deg, 1) + " deg" : "never visited (level)");
    }
    chart.scale(fixed(-limit_deg, 0) + " deg", fixed(limit_deg, 0) + " deg", true);
    return chart.finish(css);
  }
  Chart chart("Fig. 7: the policy extracted, eq. (9)" + made_by(result, preset),
              "ball position, cm", "beam angle, deg", {0.0, length_cm},
              {-limit_deg * 1.05, limit_deg * 1.05});
  chart.hline(0.0, "level", "level beam");
  chart.line(policy_steps(result), "tabular", "tabular policy");
  return chart.finish(css);
}

std::string fig8(const ExperimentResult& result, const std::string& preset,
                 const std::string& css) {
  const double length_cm = result.config.plant.beam_length_m * kCmPerM;
  const double limit_deg = action_limit_deg(result);
  Chart chart(std::string(result.config.learn.velocity_levels > 1
                              ? "Fig. 8: the network's policy at zero velocity"
                              : "Fig. 8: the policy approximated by the network") +
                  made_by(result, preset),
              "ball position, cm", "beam angle, deg", {0.0, length_cm},
              {-limit_deg * 1.05, limit_deg * 1.05});
  chart.hline(0.0, "level", "level beam");
  chart.line(policy_steps(result), "tabular", "tabular policy");
  Points curve;
  curve.reserve(result.network_curve.size());
  for (const auto& [x, angle] : result.network_curve) {
    curve.push_back({x * kCmPerM, angle * kDegPerRad});
  }
  chart.line(curve, "network", "network");
  return chart.finish(css);
}

std::string fig9(const ExperimentResult& result, const std::string& preset,
                 const std::string& css) {
  const double length_cm = result.config.plant.beam_length_m * kCmPerM;
  double end_s = result.config.learn.period_s;
  for (const auto& e : result.evaluations) {
    for (const auto& p : e.response) {
      end_s = std::max(end_s, p.time_s);
    }
  }
  Chart chart("Fig. 9: step responses from " + fixed(result.config.eval.start_m * kCmPerM, 1) +
                  " cm" + made_by(result, preset),
              "t, s", "ball position, cm", {0.0, end_s}, {0.0, length_cm});
  chart.band(result.goal_lo_m * kCmPerM, result.goal_hi_m * kCmPerM, "goal state");
  chart.hline(result.config.learn.setpoint_m * kCmPerM, "setpoint", "setpoint");
  for (const auto& e : result.evaluations) {
    Points points;
    points.reserve(e.response.size());
    for (const auto& p : e.response) {
      points.push_back({p.time_s, p.position_m * kCmPerM});
    }
    chart.line(points, e.name, e.name);
  }
  return chart.finish(css);
}

}  // namespace

const std::string& default_figure_style() {
  static const std::string kStyle =
      ".figure { font-family: 'DejaVu Sans', Arial, sans-serif; font-size: 12px; }\n"
      ".background { fill: #ffffff; }\n"
      ".title { font-size: 15px; font-weight: bold; fill: #1b1f24; }\n"
      ".axis { fill: none; stroke: #1b1f24; stroke-width: 1; }\n"
      ".grid { stroke: #d8dee4; stroke-width: 0.6; }\n"
      ".tick, .legend { fill: #1b1f24; }\n"
      ".label { fill: #1b1f24; font-size: 13px; }\n"
      ".band { fill: #2e7d32; fill-opacity: 0.12; }\n"
      ".band-key { stroke: #2e7d32; stroke-opacity: 0.3; stroke-width: 8; }\n"
      ".setpoint { stroke: #2e7d32; stroke-width: 1.2; stroke-dasharray: 6 4; }\n"
      ".level { stroke: #5d6873; stroke-width: 0.8; stroke-dasharray: 2 3; }\n"
      ".series { fill: none; stroke-width: 1.8; stroke-linejoin: round; }\n"
      ".s0 { stroke: #1f6feb; } .s1 { stroke: #ef6c00; } .s2 { stroke: #8e44ad; }\n"
      ".s3 { stroke: #c62828; } .s4 { stroke: #00838f; } .s5 { stroke: #5d6873; }\n"
      ".tabular { stroke: #8e44ad; } .network { stroke: #1f6feb; }\n"
      ".pid { stroke: #2e7d32; } .lqr { stroke: #ef6c00; }\n"
      ".cell { stroke: #ffffff; stroke-width: 0.3; }\n"
      ".unvisited { fill: #e6e6e6; }\n";
  return kStyle;
}

void write_identification_figure(const IdentRecord& record, const IdentificationResult& result,
                                 const std::filesystem::path& path) {
  const double end_s = static_cast<double>(record.position_m.size()) * record.period_s;
  double lo_cm = std::numeric_limits<double>::infinity();
  double hi_cm = -lo_cm;
  Points measured;
  Points fitted;
  Points predicted;
  for (std::size_t k = 0; k < record.position_m.size(); ++k) {
    const double t = static_cast<double>(k) * record.period_s;
    const double x = record.position_m[k] * kCmPerM;
    lo_cm = std::min(lo_cm, x);
    hi_cm = std::max(hi_cm, x);
    measured.push_back({t, x});
    if (std::isfinite(result.simulated_m[k])) {
      (k < result.validation_start ? fitted : predicted)
          .push_back({t, result.simulated_m[k] * kCmPerM});
    }
  }
  Chart chart("Identification: measured and simulated", "t, s", "ball position, cm", {0.0, end_s},
              {std::floor(lo_cm - 1.0), std::ceil(hi_cm + 1.0)});
  chart.line(measured, "s5", "measured");
  chart.line(fitted, "s0", "fitted model");
  chart.line(predicted, "s1", "predicted");
  write_file_atomically(path, chart.finish(default_figure_style()));
}

void write_figures(const ExperimentResult& result, const std::string& preset,
                   const std::filesystem::path& dir, const std::string& extra_css) {
  const std::string css = default_figure_style() + extra_css;
  write_file_atomically(dir / "fig5_trials.svg", fig5(result, preset, css));
  write_file_atomically(dir / "fig6_q.svg", fig6(result, preset, css));
  write_file_atomically(dir / "fig7_policy.svg", fig7(result, preset, css));
  write_file_atomically(dir / "fig8_network.svg", fig8(result, preset, css));
  write_file_atomically(dir / "fig9_response.svg", fig9(result, preset, css));
}

}  // namespace qbeam::daemon
