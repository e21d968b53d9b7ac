#include "commands/experiment_report.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ostream>
#include <sstream>
#include <stdexcept>

#include "common/atomic_file.hpp"
#include "common/text_format.hpp"
#include "qbeam/api/json_codec.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {
namespace {

std::string pad(const std::string& text, std::size_t width) {
  return text.size() >= width ? text : std::string(width - text.size(), ' ') + text;
}

std::string state_label(const ExperimentResult& result, int state) {
  const int velocity_levels = result.config.learn.velocity_levels;
  const int position_level = state / velocity_levels;
  return "[" + fixed(result.state_edges_m[static_cast<std::size_t>(position_level)] * kCmPerM, 0) +
         "," +
         fixed(result.state_edges_m[static_cast<std::size_t>(position_level) + 1] * kCmPerM, 0) +
         ")";
}

/// An angle as a column name or label: rounded to 1e-9 deg, so the level action computed as
/// -7.95e-16 deg reads 0.
std::string angle_name(double angle_rad) {
  const double deg = std::round(angle_rad * kDegPerRad * 1e9) / 1e9;
  return shortest(deg == 0.0 ? 0.0 : deg);
}

/// The position and velocity bins of a flat state (position-major: s = p * V + v).
struct StateBins {
  double position_lo_cm, position_hi_cm, velocity_lo_cm_s, velocity_hi_cm_s;
};
StateBins state_bins(const ExperimentResult& result, const Grid1D& velocity, Eigen::Index s) {
  const auto v_levels = static_cast<Eigen::Index>(result.config.learn.velocity_levels);
  const auto p = static_cast<std::size_t>(s / v_levels);
  const auto v = static_cast<int>(s % v_levels);
  return {result.state_edges_m[p] * kCmPerM, result.state_edges_m[p + 1] * kCmPerM,
          velocity.edge(v) * kCmPerM, velocity.edge(v + 1) * kCmPerM};
}

/// The greedy angle per (position, velocity) bin, a row per position level: the policy of a
/// state space too large to list a state a line.
void print_policy_map(const ExperimentResult& result, std::ostream& out) {
  const int v_levels = result.config.learn.velocity_levels;
  const Grid1D velocity = velocity_grid(result.config.learn);
  out << "\nPolicy (Fig. 7, eq. 9): beam angle in degrees per state; rows = ball position, "
         "columns = velocity bin centre in cm/s; . = never visited (level)\n";
  out << "  position_cm ";
  for (int v = 0; v < v_levels; ++v) {
    out << pad(fixed(velocity.centre(v) * kCmPerM, 0), 6);
  }
  out << "\n";
  const auto p_levels = result.state_edges_m.size() - 1;
  for (std::size_t p = 0; p < p_levels; ++p) {
    out << pad(fixed(0.5 * (result.state_edges_m[p] + result.state_edges_m[p + 1]) * kCmPerM, 1),
               13)
        << ' ';
    for (int v = 0; v < v_levels; ++v) {
      const auto k = p * static_cast<std::size_t>(v_levels) + static_cast<std::size_t>(v);
      out << pad(result.policy.action[k] >= 0 ? fixed(result.policy.angle_rad[k] * kDegPerRad, 0)
                                              : std::string("."),
                 6);
    }
    out << "\n";
  }
}

std::string metric_or_dash(bool present, double value, int decimals) {
  return present ? fixed(value, decimals) : "-";
}

void print_metrics_row(std::ostream& out, const std::string& name, const StepMetrics& m) {
  out << "  " << name << std::string(name.size() < 22 ? 22 - name.size() : 1, ' ')
      << pad(m.settled ? std::to_string(m.settle_index) : "-", 10)
      << pad(metric_or_dash(m.settled, m.settling_time_s, 2) + (m.settled ? " s" : "  "), 12)
      << pad(fixed(m.settled_position_m * kCmPerM, 2) + " cm", 12)
      << pad(fixed(m.overshoot_pct, 1) + " %", 10)
      << pad(metric_or_dash(m.settled, m.oscillation_pp_m * kCmPerM, 2), 10)
      << pad(fixed(m.iae_m_s * kCmPerM, 1), 10) << "\n";
}

/// learn.until=gate: the rounds it took and the last gate, with the sentence that reconciles
/// "trials settled" with a failed gate.
void print_rounds(const ExperimentResult& result, std::ostream& out) {
  if (result.config.learn.until != LearnUntil::kGate) {
    return;
  }
  const LearningRounds& r = result.rounds;
  const auto gate_text = [](const char* name, const GateResult& g) {
    return std::string(name) + (g.passed ? " passed" : " FAILED") + " (settled from " +
           std::to_string(g.settled) + " of " + std::to_string(g.starts) + " starts" +
           (g.end_stops > 0 ? ", at an end stop from " + std::to_string(g.end_stops) : "") + ")";
  };
  out << "  until the gate passes (learn.until=gate): " << r.rounds << " round"
      << (r.rounds == 1 ? "" : "s") << " of " << result.config.learn.trials << " trials, "
      << r.trials << " trials in all, " << r.restarts << " fresh Q"
      << (r.restarts == 1 ? "" : " tables") << ", " << fixed(r.plant_s, 0) << " s of plant time; "
      << (r.passed_by.empty() ? "no learned controller passed within learn.max_rounds = " +
                                    std::to_string(result.config.learn.max_rounds)
                              : r.passed_by + " passed")
      << "\n  last gate: " << gate_text("tabular", r.tabular) << "; "
      << gate_text("network", r.network)
      << "\n  (trials settle during learning; the gate tests from six starts)\n";
}

}  // namespace

void print_report(const ExperimentResult& result, std::string_view preset, std::ostream& out) {
  const auto& cfg = result.config;
  const double period = cfg.learn.period_s;
  out << "qbeam experiment: preset " << preset << ", seed " << cfg.run.seed << "\n\n";

  // The paper's figures stand beside a run of the paper's setup only: its start, setpoint and
  // period (another preset's rows beside them would compare different experiments).
  const bool papers_setup = std::abs(cfg.eval.start_m - 0.05) < 1e-9 &&
                            std::abs(cfg.learn.setpoint_m - 0.20) < 1e-9 &&
                            std::abs(period - 0.3192) < 1e-9 && cfg.learn.trials == 20;
  out << (papers_setup ? "Learning trials (paper Table 2; the paper: 14 of 20 ended by settling)\n"
                       : "Learning trials (paper Table 2; the paper's 14 of 20 settled are for its "
                         "own setup: 20 trials at 0.3192 s)\n");
  out << "  trial  start_cm  iterations  ended           return\n";
  const bool many = result.trials.size() > 40;
  for (const auto& t : result.trials) {
    if (many && t.index >= 10 && t.index + 10 < static_cast<int>(result.trials.size())) {
      if (t.index == 10) {
        out << "  ... (" << result.trials.size() - 20 << " more; all in result.json)\n";
      }
      continue;
    }
    out << pad(std::to_string(t.index + 1), 7) << pad(fixed(t.start_m * kCmPerM, 1), 10)
        << pad(std::to_string(t.iterations), 12) << "  "
        << std::string(kTrialEndNames[static_cast<std::size_t>(t.ended)])
        << std::string(t.ended == TrialEnd::kSettled ? 10 : 2, ' ') << fixed(t.trial_return, 0)
        << "\n";
  }
  out << "  settled: " << result.settled_trials << " of " << result.trials.size() << "\n";
  print_rounds(result, out);
  out << "\n";

  const auto states = result.q.rows();
  if (states <= 30) {
    out << "Q matrix (Fig. 6): rows = ball position state, columns = beam angle in degrees\n";
    out << "  state_cm ";
    for (double a : result.action_angles_rad) {
      out << pad(fixed(a * kDegPerRad, 1), 9);
    }
    out << "\n";
    for (Eigen::Index s = 0; s < states; ++s) {
      out << "  " << pad(state_label(result, static_cast<int>(s)), 8) << " ";
      for (Eigen::Index a = 0; a < result.q.cols(); ++a) {
        out << pad(fixed(result.q(s, a), 0), 9);
      }
      out << "\n";
    }
    out << "\nPolicy (Fig. 7, eq. 9): beam angle per state\n";
    for (Eigen::Index s = 0; s < states; ++s) {
      const auto k = static_cast<std::size_t>(s);
      out << "  " << pad(state_label(result, static_cast<int>(s)), 8) << " cm -> "
          << (result.policy.action[k] >= 0
                  ? fixed(result.policy.angle_rad[k] * kDegPerRad, 2) + " deg"
                  : std::string("never visited (level)"))
          << "\n";
    }
  } else {
    int visited = 0;
    for (int a : result.policy.action) {
      visited += a >= 0 ? 1 : 0;
    }
    out << "Q matrix (Fig. 6): " << states << " states x " << result.q.cols() << " actions, "
        << visited << " states visited; model sweeps " << result.model_sweeps
        << " (values in fig6_q.csv)\n";
    print_policy_map(result, out);
  }

  out << "\nNetwork (Fig. 8): " << result.network.inputs() << "-" << result.network.hidden()
      << "-1 tanh, fit RMSE " << fixed(result.fit.rmse * kDegPerRad, 3) << " deg (max "
      << fixed(result.fit.max_abs_error * kDegPerRad, 3) << " deg) after " << result.fit.iterations
      << " iterations";
  if (result.refine.generations > 0) {
    out << "; refined by " << result.refine.generations << " generations ("
        << result.refine.episodes << " simulated trials): validation return "
        << fixed(result.refine.validation_return_before, 0) << " -> "
        << fixed(result.refine.validation_return_after, 0)
        << (result.refine.kept ? ", kept" : ", not better: the fitted weights kept");
  }
  out << (result.network.inputs() > 1 ? "; curve at zero velocity\n" : "\n");
  out << "  position_cm ";
  for (std::size_t i = 0; i < result.network_curve.size(); i += 8) {
    out << pad(fixed(result.network_curve[i][0] * kCmPerM, 0), 6);
  }
  out << "\n  angle_deg   ";
  for (std::size_t i = 0; i < result.network_curve.size(); i += 8) {
    out << pad(fixed(result.network_curve[i][1] * kDegPerRad, 1), 6);
  }
  out << "\n\n";

  out << "Table 3: from " << fixed(cfg.eval.start_m * kCmPerM, 1) << " cm to "
      << fixed(cfg.learn.setpoint_m * kCmPerM, 1) << " cm, period " << period << " s, "
      << cfg.eval.iterations << " iterations; settled = stays in the goal state ["
      << fixed(result.goal_lo_m * kCmPerM, 1) << ", " << fixed(result.goal_hi_m * kCmPerM, 1)
      << "] cm\n";
  out << "  controller            iteration  settling    settled   overshoot  osc_pp_cm  "
         "IAE_cm_s\n";
  if (papers_setup) {
    out << "  paper: un-approximated        32     10.21 s      18 cm\n";
  } else {
    out << "  (the paper's rows, from 5 cm to 20 cm at 0.3192 s, are not this setup's)\n";
  }
  for (const auto& e : result.evaluations) {
    if (e.name == "network" && papers_setup) {
      out << "  paper: approximated           35     11.17 s      21 cm\n";
    }
    print_metrics_row(out, e.name, e.goal_band);
  }
  const double half_band_cm = cfg.eval.band_fraction * cfg.plant.beam_length_m * kCmPerM;
  const double goal_half_cm = 0.5 * (result.goal_hi_m - result.goal_lo_m) * kCmPerM;
  // "Tight" only when it is: on a fine grid the goal state is narrower than eval.band_fraction.
  out << "\n"
      << (half_band_cm < goal_half_cm ? "Tight band" : "Band") << ": setpoint +/- "
      << fixed(half_band_cm, 2) << " cm (eval.band_fraction, "
      << fixed(cfg.eval.band_fraction * 100.0, 1) << " % of the beam; the goal state is +/- "
      << fixed(goal_half_cm, 2) << " cm)\n";
  for (const auto& e : result.evaluations) {
    print_metrics_row(out, e.name, e.tight_band);
  }
}

void print_robustness(const std::vector<RobustnessRow>& rows, std::ostream& out) {
  out << "\nRobustness: learned on this plant, evaluated on " << (rows.empty() ? 0 : rows[0].points)
      << " rigs (c 0.2-10 1/s, rolling friction 0-40 cm/s2, servo lag 0.02-0.1 s, at 0.3192 s "
         "and 0.02 s);\nmet = from the start into +/- 1 cm and held, in under 8 s (3 s at "
         "0.02 s);\n_nominal: designed from the nominal model at the rig's period; network_rig: "
         "the "
         "network refined on the rig's model at its period, on that model's observer;\npid, lqr: "
         "designed from the rig's model\n";
  out << "  controller        met   median ITAE cm*s^2\n";
  for (const auto& row : rows) {
    out << "  " << row.controller
        << std::string(row.controller.size() < 14 ? 14 - row.controller.size() : 1, ' ')
        << pad(std::to_string(row.settled) + "/" + std::to_string(row.points), 7)
        << pad(fixed(row.median_itae_cm_s2, 1), 21) << "\n";
  }
}

void write_robustness(const std::vector<RobustnessRow>& rows,
                      const std::vector<RobustnessRun>& runs, const std::filesystem::path& dir) {
  std::ostringstream csv;
  csv << "controller,settled,points,median_itae_cm_s2\n";
  for (const auto& row : rows) {
    csv << row.controller << ',' << row.settled << ',' << row.points << ','
        << shortest(row.median_itae_cm_s2) << '\n';
  }
  std::ostringstream each;
  each << "controller,viscous_per_s,rolling_cm_s2,servo_time_constant_s,period_s,met,settled,"
          "settling_time_s,end_stop,itae_cm_s2\n";
  for (const auto& run : runs) {
    const RobustnessPoint& p = run.point;
    each << run.controller << ',' << shortest(p.viscous_per_s) << ','
         << shortest(p.rolling_m_s2 * kCmPerM) << ',' << shortest(p.servo_time_constant_s) << ','
         << shortest(p.period_s) << ',' << (run.met ? 1 : 0) << ',' << (run.settled ? 1 : 0) << ','
         << (run.settled ? shortest(run.settling_time_s) : std::string()) << ','
         << (run.end_stop ? 1 : 0) << ',' << shortest(run.itae_cm_s2) << '\n';
  }
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  write_file_atomically(dir / "robustness.csv", csv.str());
  write_file_atomically(dir / "robustness_runs.csv", each.str());
}

void write_outputs(const ExperimentResult& result, const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    throw std::runtime_error(dir.string() + ": cannot create directory: " + ec.message());
  }
  std::ostringstream fig5;
  fig5 << "trial,iteration,t_s,position_cm,velocity_cm_s,angle_deg,state\n";
  for (const auto& trial : result.trials) {
    for (std::size_t i = 0; i < trial.trajectory.size(); ++i) {
      const auto& p = trial.trajectory[i];
      fig5 << trial.index + 1 << ',' << i << ',' << shortest(p.time_s) << ','
           << shortest(p.position_m * kCmPerM) << ',' << shortest(p.velocity_m_s * kCmPerM) << ','
           << shortest(p.angle_rad * kDegPerRad) << ',' << p.state << '\n';
    }
  }
  write_file_atomically(dir / "fig5_trials.csv", fig5.str());

  // Fig. 6: a row per state, its position and velocity bins (velocity only when the state has
  // it), Q per action and the visits per action; an unvisited pair has no Q value (an empty
  // cell), not the initial 0 that would sit above every visited value.
  const bool with_velocity = result.config.learn.velocity_levels > 1;
  const Grid1D velocity = velocity_grid(result.config.learn);
  const auto bins = [&](std::ostream& row, Eigen::Index s) {
    const StateBins b = state_bins(result, velocity, s);
    row << s << ',' << shortest(b.position_lo_cm) << ',' << shortest(b.position_hi_cm);
    if (with_velocity) {
      row << ',' << shortest(b.velocity_lo_cm_s) << ',' << shortest(b.velocity_hi_cm_s);
    }
  };
  const char* bin_header =
      with_velocity ? "state,position_lo_cm,position_hi_cm,velocity_lo_cm_s,velocity_hi_cm_s"
                    : "state,position_lo_cm,position_hi_cm";
  std::ostringstream fig6;
  fig6 << bin_header;
  for (double a : result.action_angles_rad) {
    fig6 << ",q_" << angle_name(a) << "_deg";
  }
  for (double a : result.action_angles_rad) {
    fig6 << ",visits_" << angle_name(a) << "_deg";
  }
  fig6 << '\n';
  for (Eigen::Index s = 0; s < result.q.rows(); ++s) {
    bins(fig6, s);
    for (Eigen::Index a = 0; a < result.q.cols(); ++a) {
      fig6 << ',';
      if (result.visits(s, a) > 0) {
        fig6 << shortest(result.q(s, a));
      }
    }
    for (Eigen::Index a = 0; a < result.q.cols(); ++a) {
      fig6 << ',' << result.visits(s, a);
    }
    fig6 << '\n';
  }
  write_file_atomically(dir / "fig6_q.csv", fig6.str());

  std::ostringstream fig7;
  fig7 << bin_header << ",visited,action,angle_deg\n";
  for (std::size_t s = 0; s < result.policy.action.size(); ++s) {
    bins(fig7, static_cast<Eigen::Index>(s));
    fig7 << ',' << (result.policy.action[s] >= 0 ? 1 : 0) << ',' << result.policy.action[s] << ','
         << shortest(result.policy.angle_rad[s] * kDegPerRad) << '\n';
  }
  write_file_atomically(dir / "fig7_policy.csv", fig7.str());

  std::ostringstream fig8;
  fig8 << "position_cm,angle_deg\n";
  for (const auto& [x, angle] : result.network_curve) {
    fig8 << shortest(x * kCmPerM) << ',' << shortest(angle * kDegPerRad) << '\n';
  }
  write_file_atomically(dir / "fig8_network.csv", fig8.str());

  std::ostringstream fig9;
  fig9 << "controller,iteration,t_s,position_cm,angle_deg\n";
  for (const auto& e : result.evaluations) {
    for (std::size_t i = 0; i < e.response.size(); ++i) {
      const auto& p = e.response[i];
      fig9 << e.name << ',' << i << ',' << shortest(p.time_s) << ','
           << shortest(p.position_m * kCmPerM) << ',' << shortest(p.angle_rad * kDegPerRad) << '\n';
    }
  }
  write_file_atomically(dir / "fig9_response.csv", fig9.str());
  const nlohmann::json document = api::experiment_to_json(result);
  write_file_atomically(dir / "result.json", document.dump(2) + "\n");
  // What a rig's daemon takes as they are (PUT /q and PUT /network, or qbeamd deploy):
  // result.json's Q document without the model sweeps, and its network's weights.
  nlohmann::json q = document.at("q");
  q.erase("model_sweeps");
  write_file_atomically(dir / "q.json", q.dump() + "\n");
  write_file_atomically(dir / "network.json", document.at("network").at("weights").dump() + "\n");
}

}  // namespace qbeam::daemon
