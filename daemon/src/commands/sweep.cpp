#include "commands/sweep.hpp"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <charconv>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <ostream>
#include <set>
#include <sstream>
#include <thread>

#include "commands/experiment.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/text_format.hpp"
#include "qbeam/core/thread_safety.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {
namespace {

using nlohmann::json;

constexpr std::string_view kExperimentPrefix = "# qbeam sweep: preset=";
constexpr std::string_view kHeader =
    "seed,settled_trials,trials,controller,start_cm,reached_end_stop,band,settled,ends_in_band,"
    "iterations,settling_time_s,settled_position_cm,overshoot_pct,oscillation_pp_cm,itae,"
    "rounds,restarts,rounds_trials,passed_by,learning_plant_s";

std::optional<std::int64_t> parse_int(std::string_view text) {
  std::int64_t value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || ec != std::errc() || end != text.data() + text.size()) {
    return std::nullopt;
  }
  return value;
}

std::optional<double> parse_double(std::string_view text) {
  double value = 0.0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || ec != std::errc() || end != text.data() + text.size()) {
    return std::nullopt;
  }
  return value;
}

std::vector<std::string_view> split(std::string_view text, char separator) {
  std::vector<std::string_view> parts;
  std::size_t begin = 0;
  while (true) {
    const auto end = text.find(separator, begin);
    parts.push_back(text.substr(begin, end == std::string_view::npos ? end : end - begin));
    if (end == std::string_view::npos) {
      return parts;
    }
    begin = end + 1;
  }
}

SweepBand parse_band(const std::string& name) {
  if (name == "goal") {
    return SweepBand::kGoal;
  }
  if (name == "tight") {
    return SweepBand::kTight;
  }
  if (name == "wide-tabular") {
    return SweepBand::kWideTabular;
  }
  if (name == "ball") {
    return SweepBand::kBall;
  }
  throw UsageError{"--band: '" + name + "' is not one of goal, tight, wide-tabular, ball"};
}

std::string experiment_line(const std::string& preset, const std::vector<std::string>& sets) {
  std::string line(kExperimentPrefix);
  line += preset;
  for (const auto& s : sets) {
    line += " ";
    line += s;
  }
  return line;
}

/// The preset and --set assignments a runs file was made with.
std::pair<std::string, std::vector<std::string>> parse_experiment_line(const std::string& line,
                                                                       const std::string& name) {
  if (!line.starts_with(kExperimentPrefix)) {
    throw UsageError{"--merge: " + name + " line 1: not a qbeam sweep runs file"};
  }
  std::vector<std::string> words;
  std::istringstream in(line.substr(kExperimentPrefix.size()));
  for (std::string w; in >> w;) {
    words.push_back(w);
  }
  if (words.empty()) {
    throw UsageError{"--merge: " + name + " line 1: no preset"};
  }
  return {words.front(), {words.begin() + 1, words.end()}};
}

void append_metrics_row(std::ostringstream& out, const SweepRun& r, const char* band,
                        const StepMetrics& m) {
  out << r.seed << ',' << r.settled_trials << ',' << r.trials << ',' << r.controller << ','
      << shortest(r.start_m * kCmPerM) << ',' << (r.reached_end_stop ? 1 : 0) << ',' << band << ','
      << (m.settled ? 1 : 0) << ',' << (m.ends_in_band ? 1 : 0) << ',' << m.settle_index << ','
      << shortest(m.settling_time_s) << ',' << shortest(m.settled_position_m * kCmPerM) << ','
      << shortest(m.overshoot_pct) << ',' << shortest(m.oscillation_pp_m * kCmPerM) << ','
      << shortest(m.itae_m_s2 * kCmPerM) << ',' << r.rounds << ',' << r.restarts << ','
      << r.rounds_trials << ',' << r.passed_by << ',' << shortest(r.learning_plant_s) << '\n';
}

std::string spread_text(const Spread& s, double scale, int decimals, const char* unit) {
  if (s.count == 0) {
    return "-";
  }
  return fixed(s.median * scale, decimals) + unit + " [" + fixed(s.min * scale, decimals) + ", " +
         fixed(s.max * scale, decimals) + "]";
}

std::string pad_right(const std::string& text, std::size_t width) {
  return text.size() >= width ? text + " " : text + std::string(width - text.size(), ' ');
}

json spread_json(const Spread& s, double scale) {
  if (s.count == 0) {
    return json{{"count", 0}};
  }
  return json{{"count", s.count},
              {"median", s.median * scale},
              {"min", s.min * scale},
              {"max", s.max * scale}};
}

constexpr std::array<std::string_view, 4> kBandNames{"goal", "tight", "wide-tabular", "ball"};

json summary_json(const SweepSummary& s, const std::string& title) {
  json controllers = json::array();
  for (const auto& c : s.controllers) {
    controllers.push_back(json{{"controller", c.controller},
                               {"runs", c.runs},
                               {"settled", c.settled},
                               {"ends_in_band", c.ends_in_band},
                               {"settle_iterations", spread_json(c.settle_iterations, 1.0)},
                               {"settling_time_s", spread_json(c.settling_time_s, 1.0)},
                               {"settled_position_cm", spread_json(c.settled_position_m, kCmPerM)},
                               {"oscillation_pp_cm", spread_json(c.oscillation_pp_m, kCmPerM)},
                               {"all_starts_runs", c.all_starts_runs},
                               {"all_starts_settled", c.all_starts_settled},
                               {"end_stop_runs", c.end_stop_runs}});
  }
  return json{
      {"experiment", title},
      {"band", kBandNames[static_cast<std::size_t>(s.band)]},
      {"seeds", s.seeds},
      {"reference_start_cm", s.reference_start_m * kCmPerM},
      {"setpoint_cm", s.setpoint_m * kCmPerM},
      {"learning_trials_settled", spread_json(s.settled_trials, 1.0)},
      {"trials_per_seed", s.trials_per_seed},
      {"until_gate", s.until_gate ? json{{"passed", s.gate_passed},
                                         {"rounds", spread_json(s.rounds, 1.0)},
                                         {"trials", spread_json(s.rounds_trials, 1.0)},
                                         {"restarts", s.restarts},
                                         {"learning_plant_s", spread_json(s.learning_plant_s, 1.0)}}
                                  : json(nullptr)},
      {"controllers", controllers},
      {"network_vs_tabular",
       {{"closer_to_setpoint", s.network_closer},
        {"both_settled", s.both_settled},
        {"smaller_oscillation", s.network_smaller_osc},
        {"settles_later", s.network_later}}},
      {"paper",
       {{"learning_trials_settled", 14},
        {"tabular", {{"iteration", 32}, {"settling_time_s", 10.21}, {"settled_position_cm", 18}}},
        {"network",
         {{"iteration", 35}, {"settling_time_s", 11.17}, {"settled_position_cm", 21}}}}}};
}

std::string summary_csv(const SweepSummary& s) {
  std::ostringstream out;
  out << "controller,runs,settled,ends_in_band,iterations_median,iterations_min,iterations_max,"
         "settling_time_s_median,settling_time_s_min,settling_time_s_max,settled_position_cm_"
         "median,settled_position_cm_min,settled_position_cm_max,oscillation_pp_cm_median,"
         "all_starts_runs,all_starts_settled,end_stop_runs\n";
  for (const auto& c : s.controllers) {
    const auto three = [&](const Spread& sp, double scale) {
      return sp.count == 0 ? std::string(",,")
                           : shortest(sp.median * scale) + "," + shortest(sp.min * scale) + "," +
                                 shortest(sp.max * scale);
    };
    out << c.controller << ',' << c.runs << ',' << c.settled << ',' << c.ends_in_band << ','
        << three(c.settle_iterations, 1.0) << ',' << three(c.settling_time_s, 1.0) << ','
        << three(c.settled_position_m, kCmPerM) << ','
        << (c.oscillation_pp_m.count == 0 ? "" : shortest(c.oscillation_pp_m.median * kCmPerM))
        << ',' << c.all_starts_runs << ',' << c.all_starts_settled << ',' << c.end_stop_runs
        << '\n';
  }
  return out.str();
}

std::vector<SweepRun> run_seeds(const ExperimentConfig& config,
                                const std::vector<std::int64_t>& seeds, int jobs, bool progress,
                                std::ostream& err) {
  std::vector<std::vector<SweepRun>> per_seed(seeds.size());
  std::atomic<std::size_t> next{0};
  Mutex progress_mutex;
  std::size_t done = 0;
  const bool tty = isatty(STDERR_FILENO) == 1;
  const auto work = [&] {
    for (std::size_t i = next++; i < seeds.size(); i = next++) {
      per_seed[i] = sweep_seed(config, seeds[i]);
      const MutexLock lock(progress_mutex);
      ++done;
      // Every seed on a terminal, every tenth of the way otherwise (a log stays short).
      if (progress && (tty || done * 10 / seeds.size() != (done - 1) * 10 / seeds.size())) {
        err << (tty ? "\r" : "") << "qbeamd experiment: " << done << " of " << seeds.size()
            << " seeds" << (tty && done < seeds.size() ? "" : "\n") << std::flush;
      }
    }
  };
  const auto workers_wanted = static_cast<std::size_t>(std::max(jobs, 1));
  std::vector<std::jthread> workers;
  for (std::size_t j = 1; j < std::min(workers_wanted, seeds.size()); ++j) {
    workers.emplace_back(work);
  }
  work();
  workers.clear();
  std::vector<SweepRun> runs;
  for (auto& rows : per_seed) {
    runs.insert(runs.end(), rows.begin(), rows.end());
  }
  return runs;
}

}  // namespace

std::vector<std::int64_t> parse_seed_list(const std::string& spec) {
  std::vector<std::int64_t> seeds;
  std::set<std::int64_t> seen;
  constexpr std::int64_t kMaxSeeds = 1'000'000;
  for (const auto part : split(spec, ',')) {
    const auto dash = part.find('-');
    const auto lo = parse_int(part.substr(0, dash));
    const auto hi = dash == std::string_view::npos ? lo : parse_int(part.substr(dash + 1));
    if (!lo || !hi || *lo < 0 || *hi < *lo) {
      throw UsageError{"--seeds: '" + std::string(part) +
                       "' is not a seed or an ascending range such as 21-220"};
    }
    if (*hi - *lo >= kMaxSeeds ||
        seeds.size() + static_cast<std::size_t>(*hi - *lo) > static_cast<std::size_t>(kMaxSeeds)) {
      throw UsageError{"--seeds: more than 1000000 seeds"};
    }
    for (std::int64_t s = *lo; s <= *hi; ++s) {
      if (!seen.insert(s).second) {
        throw UsageError{"--seeds: seed " + std::to_string(s) + " is listed twice"};
      }
      seeds.push_back(s);
    }
  }
  return seeds;
}

std::pair<int, int> parse_shard(const std::string& spec) {
  const auto slash = spec.find('/');
  const auto k = slash == std::string::npos ? std::nullopt
                                            : parse_int(std::string_view(spec).substr(0, slash));
  const auto n = slash == std::string::npos ? std::nullopt
                                            : parse_int(std::string_view(spec).substr(slash + 1));
  if (!k || !n || *n < 1 || *k < 1 || *k > *n || *n > 1'000'000) {
    throw UsageError{"--shard: '" + spec + "' is not K/N with 1 <= K <= N, e.g. 3/8"};
  }
  return {static_cast<int>(*k), static_cast<int>(*n)};
}

std::vector<std::int64_t> shard_seeds(const std::vector<std::int64_t>& seeds, int k, int n) {
  std::vector<std::int64_t> slice;
  const auto step = static_cast<std::size_t>(n);
  for (auto i = static_cast<std::size_t>(k - 1); i < seeds.size(); i += step) {
    slice.push_back(seeds[i]);
  }
  return slice;
}

std::string runs_to_csv(const std::vector<SweepRun>& runs, const std::string& experiment) {
  std::ostringstream out;
  out << experiment << '\n' << kHeader << '\n';
  for (const auto& r : runs) {
    append_metrics_row(out, r, "goal", r.goal_band);
    append_metrics_row(out, r, "tight", r.tight_band);
    append_metrics_row(out, r, "ball", r.ball_band);
  }
  return out.str();
}

std::vector<SweepRun> runs_from_csv(const std::string& text, const std::string& name,
                                    std::string& experiment) {
  std::istringstream in(text);
  std::string line;
  if (!std::getline(in, experiment) || !std::getline(in, line) || line != kHeader) {
    throw UsageError{"--merge: " + name + ": not a qbeam sweep runs file (first two lines)"};
  }
  std::vector<SweepRun> runs;
  int line_number = 2;
  const auto bad = [&](const std::string& what) {
    return UsageError{"--merge: " + name + " line " + std::to_string(line_number) + ": " + what};
  };
  while (std::getline(in, line)) {
    ++line_number;
    const auto f = split(line, ',');
    // 15: files written before learn.until, 19: before learning_plant_s.
    if (f.size() != 20 && f.size() != 19 && f.size() != 15) {
      throw bad("expected 20 fields, got " + std::to_string(f.size()));
    }
    const auto seed = parse_int(f[0]);
    const auto settled_trials = parse_int(f[1]);
    const auto trials = parse_int(f[2]);
    std::array<std::optional<double>, 7> numbers{
        parse_double(f[4]),  parse_double(f[10]), parse_double(f[11]), parse_double(f[12]),
        parse_double(f[13]), parse_double(f[14]), parse_double(f[9])};
    if (!seed || !settled_trials || !trials ||
        std::any_of(numbers.begin(), numbers.end(), [](const auto& v) { return !v; })) {
      throw bad("a number field is not a number");
    }
    StepMetrics m;
    m.settled = f[7] == "1";
    m.ends_in_band = f[8] == "1";
    m.settle_index = static_cast<int>(*numbers[6]);
    m.settling_time_s = *numbers[1];
    m.settled_position_m = *numbers[2] / kCmPerM;
    m.overshoot_pct = *numbers[3];
    m.oscillation_pp_m = *numbers[4] / kCmPerM;
    m.itae_m_s2 = *numbers[5] / kCmPerM;
    const double start_m = *numbers[0] / kCmPerM;
    if (f[6] == "goal") {
      SweepRun run;
      run.seed = *seed;
      run.settled_trials = static_cast<int>(*settled_trials);
      run.trials = static_cast<int>(*trials);
      run.rounds_trials = run.trials;
      run.controller = std::string(f[3]);
      run.start_m = start_m;
      run.reached_end_stop = f[5] == "1";
      run.goal_band = m;
      if (f.size() >= 19) {
        const auto rounds = parse_int(f[15]);
        const auto restarts = parse_int(f[16]);
        const auto rounds_trials = parse_int(f[17]);
        if (!rounds || !restarts || !rounds_trials) {
          throw bad("a number field is not a number");
        }
        run.rounds = static_cast<int>(*rounds);
        run.restarts = static_cast<int>(*restarts);
        run.rounds_trials = static_cast<int>(*rounds_trials);
        run.passed_by = std::string(f[18]);
      }
      if (f.size() == 20) {
        const auto plant_s = parse_double(f[19]);
        if (!plant_s) {
          throw bad("learning_plant_s is not a number");
        }
        run.learning_plant_s = *plant_s;
      }
      runs.push_back(std::move(run));
    } else if (f[6] == "tight" || f[6] == "ball") {
      if (runs.empty() || runs.back().seed != *seed || runs.back().controller != f[3] ||
          std::abs(runs.back().start_m - start_m) > 1e-9) {
        throw bad("a " + std::string(f[6]) + "-band row without its goal-band row before it");
      }
      (f[6] == "tight" ? runs.back().tight_band : runs.back().ball_band) = m;
    } else {
      throw bad("band '" + std::string(f[6]) + "' is not goal, tight or ball");
    }
  }
  return runs;
}

void print_sweep_table(const SweepSummary& s, const ExperimentConfig& config,
                       const std::string& title, std::ostream& out) {
  const double sp_cm = s.setpoint_m * kCmPerM;
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  const double half_band_cm = config.eval.band_fraction * config.plant.beam_length_m * kCmPerM;
  const std::string goal = "the goal state [" + fixed(space.goal_lo_m() * kCmPerM, 0) + ", " +
                           fixed(space.goal_hi_m() * kCmPerM, 0) + ") cm";
  const std::string tight =
      "[" + fixed(sp_cm - half_band_cm, 1) + ", " + fixed(sp_cm + half_band_cm, 1) + ") cm";
  out << title << ", " << s.seeds << " seeds\n";
  switch (s.band) {
    case SweepBand::kGoal:
      out << "Band: " << goal << " for every controller\n";
      break;
    case SweepBand::kTight:
      out << "Band: " << tight << " for every controller\n";
      break;
    case SweepBand::kBall:
      out << "Band: " << tight
          << " for every controller, on the simulated ball's true position (no sensor noise)\n";
      break;
    case SweepBand::kWideTabular:
      out << "Band: WIDE FOR TABULAR (the paper's option): tabular in " << goal
          << ", the others in " << tight << "\n";
      break;
  }
  out << "Settled = in the band from the settling iteration to the end of the run, and for at "
         "least "
      << config.learn.settle_iterations << " periods; values are median [min, max]\n\n";
  const bool paper = s.trials_per_seed == 20 && std::abs(config.learn.period_s - 0.3192) < 1e-9;
  if (s.until_gate) {
    // Each seed's final Q learned from 1 to restart_rounds rounds of trials.
    out << "Learning trials that ended settled: " << spread_text(s.settled_trials, 1.0, 1, "")
        << " of the final Q's " << spread_text(s.trials_of_q, 1.0, 0, "") << " per seed\n";
  } else {
    out << "Learning trials that ended settled: " << spread_text(s.settled_trials, 1.0, 1, "")
        << " of " << s.trials_per_seed << " per seed" << (paper ? "   (paper: 14 of 20)" : "")
        << "\n";
  }
  if (s.until_gate) {
    out << "Until the gate passes (learn.until=gate: rounds of " << config.learn.trials
        << " trials, a fresh Q every " << config.learn.restart_rounds << " rounds, at most "
        << config.learn.max_rounds << "): a learned controller passed on " << s.gate_passed
        << " of " << s.seeds << " seeds; rounds " << spread_text(s.rounds, 1.0, 0, "")
        << ", trials " << spread_text(s.rounds_trials, 1.0, 0, "") << ", fresh Q tables "
        << s.restarts << " in all; plant time learning "
        << spread_text(s.learning_plant_s, 1.0, 0, " s") << "\n";
  }
  out << "\n";

  out << "From " << fixed(s.reference_start_m * kCmPerM, 1) << " cm to " << fixed(sp_cm, 1)
      << " cm, " << config.eval.iterations << " iterations of " << config.learn.period_s << " s\n";
  out << "  " << pad_right("controller", 17) << pad_right("settled", 10)
      << pad_right("iteration", 18) << pad_right("settling time s", 24)
      << pad_right("settled position cm", 24) << "oscillation pp cm\n";
  const bool paper_setup =
      paper && std::abs(s.reference_start_m - 0.05) < 1e-9 && std::abs(s.setpoint_m - 0.20) < 1e-9;
  for (const auto& c : s.controllers) {
    if (paper_setup && c.controller == "tabular") {
      out << "  " << pad_right("paper tabular", 17) << pad_right("yes", 10) << pad_right("32", 18)
          << pad_right("10.21", 24) << pad_right("18", 24) << "\n";
    }
    if (paper_setup && c.controller == "network") {
      out << "  " << pad_right("paper network", 17) << pad_right("yes", 10) << pad_right("35", 18)
          << pad_right("11.17", 24) << pad_right("21 (closer)", 24) << "smaller\n";
    }
    out << "  " << pad_right(c.controller, 17)
        << pad_right(std::to_string(c.settled) + "/" + std::to_string(c.runs), 10)
        << pad_right(spread_text(c.settle_iterations, 1.0, 0, ""), 18)
        << pad_right(spread_text(c.settling_time_s, 1.0, 2, ""), 24)
        << pad_right(spread_text(c.settled_position_m, kCmPerM, 1, ""), 24)
        << spread_text(c.oscillation_pp_m, kCmPerM, 2, "") << "\n";
  }
  out << "\nNetwork against tabular, seed by seed: closer to " << fixed(sp_cm, 0) << " cm on "
      << s.network_closer << " of " << s.seeds << "; where both settled (" << s.both_settled
      << "), smaller oscillation on " << s.network_smaller_osc << " and later settling on "
      << s.network_later << (paper_setup ? "  (paper: closer, smaller, a little later)" : "")
      << "\n\n";
  std::string starts;
  for (const double start : sweep_starts_m(config)) {
    starts += (starts.empty() ? "" : ", ") + fixed(start * kCmPerM, 0);
  }
  out << "From every start (" << starts << " cm):\n";
  for (const auto& c : s.controllers) {
    out << "  " << pad_right(c.controller, 17) << "settled " << c.all_starts_settled << "/"
        << c.all_starts_runs << ", reached an end stop in " << c.end_stop_runs << "\n";
  }
}

int run_sweep_command(const SweepCommandOptions& options, std::ostream& out, std::ostream& err) {
  const SweepBand band = parse_band(options.band);
  std::vector<SweepRun> runs;
  std::string experiment;
  std::string label;
  if (!options.merge.empty()) {
    std::set<std::pair<std::int64_t, std::string>> seen;
    for (const auto& file : options.merge) {
      std::string text;
      try {
        text = read_text_file(file);
      } catch (const std::exception& e) {
        throw UsageError{"--merge: " + std::string(e.what())};
      }
      std::string line;
      auto part = runs_from_csv(text, file, line);
      if (experiment.empty()) {
        experiment = line;
      } else if (line != experiment) {
        std::string message = "--merge: " + file + " is of another experiment ('";
        message += line;
        message += "', not '";
        message += experiment;
        message += "')";
        throw UsageError{message};
      }
      for (const auto& r : part) {
        if (!seen.insert({r.seed, r.controller + "@" + shortest(r.start_m)}).second) {
          throw UsageError{"--merge: seed " + std::to_string(r.seed) + " is in two files"};
        }
      }
      runs.insert(runs.end(), part.begin(), part.end());
    }
    std::stable_sort(runs.begin(), runs.end(),
                     [](const SweepRun& a, const SweepRun& b) { return a.seed < b.seed; });
    label = std::to_string(options.merge.size()) + " merged files";
  }
  const auto [preset, sets] = options.merge.empty()
                                  ? std::pair{options.preset, options.assignments}
                                  : parse_experiment_line(experiment, options.merge.front());
  const ExperimentConfig config = build_config(preset, std::nullopt, sets);
  if (options.merge.empty()) {
    if (options.seeds.empty()) {
      throw UsageError{"--seeds: required with --shard, e.g. --seeds 21-220"};
    }
    std::vector<std::int64_t> seeds = parse_seed_list(options.seeds);
    label = "seeds " + options.seeds;
    if (!options.shard.empty()) {
      const auto [k, n] = parse_shard(options.shard);
      seeds = shard_seeds(seeds, k, n);
      label += ", shard " + options.shard;
    }
    const int jobs = options.jobs > 0
                         ? options.jobs
                         : static_cast<int>(std::max(1U, std::thread::hardware_concurrency()));
    experiment = experiment_line(preset, sets);
    runs = run_seeds(config, seeds, jobs, options.progress, err);
    // The table is computed from what runs.csv holds (9 significant digits), as --merge computes
    // it from the shards' files: both give the same figures to the last digit.
    std::string line;
    runs = runs_from_csv(runs_to_csv(runs, experiment), "the runs", line);
  }
  const std::string title = "qbeam experiment: preset " + preset + ", " + label;
  if (!options.out_dir.empty()) {
    const std::filesystem::path dir(options.out_dir);
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) {
      throw Error{"--out: cannot create " + dir.string() + ": " + ec.message(), 1};
    }
    write_file_atomically(dir / "runs.csv", runs_to_csv(runs, experiment));
  }
  if (!options.shard.empty()) {
    // A shard's product is its runs file: on stdout unless --out names a directory.
    if (options.out_dir.empty()) {
      out << runs_to_csv(runs, experiment);
    } else {
      out << title << ": " << runs.size() << " runs in " << options.out_dir << "/runs.csv\n";
    }
    return 0;
  }
  SweepSummary summary = summarize_sweep(runs, config.eval.start_m, config.learn.setpoint_m, band);
  summary.until_gate = config.learn.until == LearnUntil::kGate;
  if (!options.out_dir.empty()) {
    const std::filesystem::path dir(options.out_dir);
    write_file_atomically(dir / "summary.csv", summary_csv(summary));
    write_file_atomically(dir / "summary.json", summary_json(summary, title).dump(2) + "\n");
  }
  if (options.json) {
    out << summary_json(summary, title).dump(2) << "\n";
  } else {
    print_sweep_table(summary, config, title, out);
    if (!options.out_dir.empty()) {
      out << "\nWrote runs.csv, summary.csv and summary.json to " << options.out_dir << "\n";
    }
  }
  return 0;
}

}  // namespace qbeam::daemon
