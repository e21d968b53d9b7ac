// Drives the real qbeamd binary as a user does, and checks what it prints, writes and returns.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "support/qbeamd_command.hpp"
#include "support/temp_dir.hpp"

namespace qbeam {
namespace {

namespace fs = std::filesystem;

using test::Outcome;
using test::slurp;

class Cli : public test::TempDirTest {
 protected:
  Outcome qbeamd(const std::string& args) { return test::run_qbeamd(dir_, args); }
};

int lines(const std::string& text) {
  int n = 0;
  for (char c : text) {
    n += c == '\n' ? 1 : 0;
  }
  return n;
}

TEST_F(Cli, BadPresetIsOneLineNamingItExitTwoAndNothingWritten) {
  const fs::path out = dir_ / "results";
  const Outcome run = qbeamd("experiment --preset nope --out " + out.string());
  EXPECT_EQ(run.status, 2);
  EXPECT_EQ(run.err,
            "qbeamd: error: --preset: unknown preset 'nope' (known: paper, fine, "
            "light-friction, paper-rig)\n");
  EXPECT_TRUE(run.out.empty());
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(Cli, BadKeyAndBadValueAreNamed) {
  Outcome run = qbeamd("experiment --set learn.nope=3");
  EXPECT_EQ(run.status, 2);
  EXPECT_EQ(run.err, "qbeamd: error: --set unknown key 'learn.nope'\n");
  run = qbeamd("experiment --set learn.gamma=2");
  EXPECT_EQ(run.status, 2);
  EXPECT_EQ(run.err, "qbeamd: error: --set learn.gamma: 2 is outside [0, 1]\n");
  run = qbeamd("experiment --set learn.trials");
  EXPECT_EQ(run.status, 2);
  EXPECT_EQ(lines(run.err), 1);
  EXPECT_NE(run.err.find("key=value"), std::string::npos);
  run = qbeamd("experiment --set learn.setpoint_cm=45");
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("learn.setpoint_cm"), std::string::npos);
  run = qbeamd("experiment --seed -4");
  EXPECT_EQ(run.status, 2);
  EXPECT_EQ(lines(run.err), 1);
  run = qbeamd("experiment --bogus");
  EXPECT_EQ(run.status, 2);
  EXPECT_EQ(lines(run.err), 1);
}

TEST_F(Cli, JsonOutputIsThePapersExperiment) {
  const Outcome run = qbeamd("experiment --preset paper --seed 1 --json");
  ASSERT_EQ(run.status, 0) << run.err;
  const auto j = nlohmann::json::parse(run.out);
  EXPECT_EQ(j.at("trials").size(), 20U);
  int settled = 0;
  for (const auto& t : j.at("trials")) {
    settled += t.at("ended") == "settled" ? 1 : 0;
  }
  EXPECT_EQ(j.at("settled_trials"), settled);
  EXPECT_EQ(j.at("q").at("values").size(), 5U);
  EXPECT_EQ(j.at("config").at("learn.period_s"), 0.3192);
  EXPECT_TRUE(j.at("evaluation").contains("network"));
}

TEST_F(Cli, ReportShowsTheTablesBesideThePapersFigures) {
  const Outcome run = qbeamd("experiment --preset paper");
  ASSERT_EQ(run.status, 0) << run.err;
  for (const char* text :
       {" of 20\n", "Q matrix (Fig. 6)", "Policy (Fig. 7", "Network (Fig. 8)", "Table 3",
        "paper: un-approximated        32", "paper: approximated           35", "  lqr", "  pid"}) {
    EXPECT_NE(run.out.find(text), std::string::npos) << text;
  }
}

// Another setup's report does not print the paper's figures as if they were its own.
TEST_F(Cli, AnotherSetupsReportDoesNotClaimThePapersFigures) {
  const Outcome run = qbeamd("experiment --preset paper --set eval.start_cm=15");
  ASSERT_EQ(run.status, 0) << run.err;
  EXPECT_EQ(run.out.find("paper: un-approximated"), std::string::npos) << run.out;
  EXPECT_EQ(run.out.find("the paper: 14 of 20 ended"), std::string::npos);
  EXPECT_NE(run.out.find("the paper's rows, from 5 cm to 20 cm at 0.3192 s, are not this setup's"),
            std::string::npos);
}

TEST_F(Cli, OutWritesOneCsvPerFigureAndTheResult) {
  const fs::path out = dir_ / "results";
  const Outcome run = qbeamd("experiment --preset paper --json --out " + out.string());
  ASSERT_EQ(run.status, 0) << run.err;
  EXPECT_EQ(nlohmann::json::parse(slurp(out / "result.json")), nlohmann::json::parse(run.out));
  const auto result = nlohmann::json::parse(run.out);
  std::size_t expected_rows = 1;
  for (const auto& t : result.at("trials")) {
    expected_rows += t.at("iterations").get<std::size_t>() + 1;
  }
  EXPECT_EQ(static_cast<std::size_t>(lines(slurp(out / "fig5_trials.csv"))), expected_rows);
  EXPECT_EQ(slurp(out / "fig6_q.csv").substr(0, 36), "state,position_lo_cm,position_hi_cm,");
  EXPECT_EQ(lines(slurp(out / "fig6_q.csv")), 6);
  EXPECT_EQ(lines(slurp(out / "fig7_policy.csv")), 6);
  EXPECT_EQ(lines(slurp(out / "fig8_network.csv")), 82);
  EXPECT_EQ(lines(slurp(out / "fig9_response.csv")), 1 + 4 * 120);
  for (const auto& entry : fs::directory_iterator(out)) {
    EXPECT_NE(entry.path().extension(), ".tmp") << entry.path();
  }
}

// Figs. 5-9 as SVG beside the CSVs, well-formed XML, with the series and cells the data has, and
// a person's stylesheet after the default one.
TEST_F(Cli, OutDrawsThePapersFiguresAndTakesAStyle) {
  const fs::path out = dir_ / "figures";
  std::ofstream(dir_ / "print.css") << ".series { stroke-width: 3; } .lqr { stroke: black; }\n";
  const Outcome run = qbeamd("experiment --preset paper --out " + out.string() +
                             " --figure-style " + (dir_ / "print.css").string());
  ASSERT_EQ(run.status, 0) << run.err;
  // Python's XML parser reads each figure and counts what it holds.
  const fs::path counts = dir_ / "counts.txt";
  const std::string check =
      "python3 -c \"import sys, xml.etree.ElementTree as ET\n"
      "ns = '{http://www.w3.org/2000/svg}'\n"
      "for name in sys.argv[1:]:\n"
      "    root = ET.parse(name).getroot()\n"
      "    lines = [(p.get('data-label'), p.get('data-points')) for p in root.iter(ns + "
      "'polyline')]\n"
      "    cells = [c for c in root.iter(ns + 'rect') if 'cell' in (c.get('class') or '')]\n"
      "    style = root.find(ns + 'style').text\n"
      "    print(name.rsplit('/', 1)[1], len(cells), 'stroke: black' in style, *[l + '=' + n for "
      "l, n in lines])\n"
      "    title = [t.text for t in root.iter(ns + 'text') if t.get('class') == 'title']\n"
      "    greedy = sum(1 for c in cells if c.get('data-greedy'))\n"
      "    print('  ' + title[0] + ' | greedy cells ' + str(greedy))\n"
      "\" " +
      (out / "fig5_trials.svg").string() + " " + (out / "fig6_q.svg").string() + " " +
      (out / "fig7_policy.svg").string() + " " + (out / "fig8_network.svg").string() + " " +
      (out / "fig9_response.svg").string() + " > " + counts.string();
  ASSERT_EQ(std::system(check.c_str()), 0);  // NOLINT(cert-env33-c)
  std::istringstream listing(slurp(counts));
  std::string line;
  std::vector<std::string> figures;
  std::vector<std::string> titles;
  while (std::getline(listing, line)) {
    (line.starts_with("  ") ? titles : figures).push_back(line);
  }
  ASSERT_EQ(figures.size(), 5U) << slurp(counts);
  ASSERT_EQ(titles.size(), 5U) << slurp(counts);
  // Every figure names what made it; Fig. 6 outlines the greedy action of each of the 5 states.
  for (const auto& title : titles) {
    EXPECT_NE(title.find(" (preset paper, seed 1) | "), std::string::npos) << title;
  }
  EXPECT_NE(titles[0].find("trials 1, 10, 15 (the paper's) and the last"), std::string::npos);
  EXPECT_NE(titles[1].find("| greedy cells 5"), std::string::npos) << titles[1];
  // Fig. 6's colour scale ends at the data's extremes, as its labels say.
  const std::string fig6_svg = slurp(out / "fig6_q.svg");
  const auto q_result = nlohmann::json::parse(slurp(out / "result.json"));
  double q_lo = 1e300;
  double q_hi = -1e300;
  for (std::size_t s = 0; s < q_result.at("q").at("values").size(); ++s) {
    for (std::size_t a = 0; a < q_result.at("q").at("values").at(s).size(); ++a) {
      if (q_result.at("q").at("visits").at(s).at(a).get<int>() > 0) {
        q_lo = std::min(q_lo, q_result.at("q").at("values").at(s).at(a).get<double>());
        q_hi = std::max(q_hi, q_result.at("q").at("values").at(s).at(a).get<double>());
      }
    }
  }
  EXPECT_NE(fig6_svg.find(">Q " + std::to_string(std::lround(q_lo)) + "<"), std::string::npos)
      << q_lo;
  EXPECT_NE(fig6_svg.find(">Q " + std::to_string(std::lround(q_hi)) + "<"), std::string::npos)
      << q_hi;
  // Fig. 5: trials 1, 10, 15 and 20, each with its iterations + 1 samples.
  const auto result = nlohmann::json::parse(slurp(out / "result.json"));
  const auto& trials = result.at("trials");
  std::string fig5 = "fig5_trials.svg 0 True";
  for (const std::size_t i : {std::size_t{0}, std::size_t{9}, std::size_t{14}, std::size_t{19}}) {
    fig5 += " trial " + std::to_string(i + 1) + " (" + trials.at(i).at("ended").get<std::string>() +
            ")=" + std::to_string(trials.at(i).at("iterations").get<int>() + 1);
  }
  EXPECT_EQ(figures[0], fig5);
  EXPECT_EQ(figures[1], "fig6_q.svg 50 True");                        // 5 states x 10 actions
  EXPECT_EQ(figures[2], "fig7_policy.svg 0 True tabular policy=10");  // 5 steps
  EXPECT_EQ(figures[3], "fig8_network.svg 0 True tabular policy=10 network=81");
  EXPECT_EQ(figures[4], "fig9_response.svg 0 True tabular=120 network=120 pid=120 lqr=120");

  // A style that cannot be read fails before the run, naming the file.
  const Outcome missing =
      qbeamd("experiment --out " + out.string() + " --figure-style " + (dir_ / "no.css").string());
  EXPECT_EQ(missing.status, 2);
  EXPECT_NE(missing.err.find("--figure-style: cannot read"), std::string::npos) << missing.err;
  EXPECT_EQ(qbeamd("experiment --figure-style " + (dir_ / "print.css").string()).status, 2);
}

// The fine preset's report and files: a policy section, a band named for what it is, the
// velocity bins in the CSVs and result.json, round column names, unvisited pairs without a value.
TEST_F(Cli, TheFinePresetsReportAndFilesNameTheirBins) {
  const fs::path out = dir_ / "fine";
  const Outcome run = qbeamd(
      "experiment --preset fine --set learn.trials=30 --set net.refine_generations=2 --out " +
      out.string());
  ASSERT_EQ(run.status, 0) << run.err;
  EXPECT_NE(run.out.find("; refined by 2 generations (320 simulated trials): validation return "),
            std::string::npos)
      << run.out;
  EXPECT_NE(run.out.find("Policy (Fig. 7, eq. 9): beam angle in degrees per state; rows = ball "
                         "position, columns = velocity bin centre"),
            std::string::npos)
      << run.out;
  EXPECT_NE(run.out.find("\nBand: setpoint +/- 1.00 cm"), std::string::npos) << run.out;
  EXPECT_EQ(run.out.find("Tight band"), std::string::npos);
  EXPECT_EQ(run.out.find("-0.0"), std::string::npos);
  const std::string fig6 = slurp(out / "fig6_q.csv");
  const std::string header = fig6.substr(0, fig6.find('\n'));
  EXPECT_EQ(header.rfind("state,position_lo_cm,position_hi_cm,velocity_lo_cm_s,velocity_hi_cm_s,"
                         "q_-6_deg,",
                         0),
            0U)
      << header;
  EXPECT_NE(header.find(",q_0_deg,"), std::string::npos) << header;
  EXPECT_NE(header.find(",visits_6_deg"), std::string::npos) << header;
  EXPECT_EQ(header.find("e-"), std::string::npos) << header;
  // State 0 (the first 0.98 cm, -15 to -13 cm/s) is never reached in 30 trials: no Q values.
  EXPECT_EQ(fig6.substr(fig6.find('\n') + 1, 46), "0,0,0.975609756,-15,-13,,,,,,,,,,,,,,0,0,0,0,0")
      << fig6.substr(0, 400);
  const std::string fig7 = slurp(out / "fig7_policy.csv");
  EXPECT_EQ(fig7.substr(0, fig7.find('\n')),
            "state,position_lo_cm,position_hi_cm,velocity_lo_cm_s,velocity_hi_cm_s,visited,action,"
            "angle_deg");
  const auto result = nlohmann::json::parse(slurp(out / "result.json"));
  const auto& edges = result.at("q").at("velocity_edges_cm_s");
  ASSERT_EQ(edges.size(), 16U);
  EXPECT_DOUBLE_EQ(edges.front().get<double>(), -15.0);
  EXPECT_DOUBLE_EQ(edges.back().get<double>(), 15.0);
}

// The completion and the manual page come from the command line itself: every command and
// option it has, in valid bash and in man macros that render.
TEST_F(Cli, CompletionAndManualPageListEveryCommand) {
  const Outcome completion = qbeamd("completion bash");
  ASSERT_EQ(completion.status, 0) << completion.err;
  std::ofstream(dir_ / "qbeamd.bash") << completion.out;
  // What bash asks for: the words so far, the one being completed.
  std::ofstream(dir_ / "complete.sh")
      << "source " << (dir_ / "qbeamd.bash").string() << "\n"
      << "COMP_WORDS=(qbeamd serve --pre); COMP_CWORD=2; _qbeamd; echo \"${COMPREPLY[*]}\"\n"
      << "COMP_WORDS=(qbeamd serve --preset ''); COMP_CWORD=3; _qbeamd; echo \"${COMPREPLY[*]}\"\n"
      << "COMP_WORDS=(qbeamd ''); COMP_CWORD=1; _qbeamd; echo \"${COMPREPLY[*]}\"\n";
  const std::string script =
      "bash " + (dir_ / "complete.sh").string() + " > " + (dir_ / "completed").string();
  ASSERT_EQ(std::system(script.c_str()), 0);  // NOLINT(cert-env33-c)
  EXPECT_EQ(
      slurp(dir_ / "completed"),
      "--preset\npaper fine light-friction paper-rig\nexperiment identify simulate serve deploy "
      "commission ports "
      "calibrate params completion --help --version\n");
  EXPECT_EQ(qbeamd("completion zsh").status, 2);

  const Outcome manual = qbeamd("manual");
  ASSERT_EQ(manual.status, 0) << manual.err;
  for (const char* text :
       {".TH QBEAMD 1", ".SS \"qbeamd serve\"", ".SS \"qbeamd identify\"",
        ".SS \"qbeamd commission\"", "\\fB\\-\\-figure\\-style\\fR",
        "\\fB\\-\\-plant\\-profile\\fR", "\\fB\\-\\-plant\\fR", ".SH EXIT STATUS"}) {
    EXPECT_NE(manual.out.find(text), std::string::npos) << text;
  }
  EXPECT_EQ(manual.out.find(".SS \"qbeamd manual\""), std::string::npos);  // hidden
}

// Learned on the nominal plant, every controller on the 96 rigs of the grid: the model-based
// baselines designed from each rig's model meet the target on every one (their design's test is
// in tests/core); designed from the nominal model they are listed as well. The paper's preset does
// not refine its network, so it has no network_rig row (tests/core/robustness_test.cpp has it).
TEST_F(Cli, TheRobustnessTableCountsTheRigsEachControllerHolds) {
  const fs::path out = dir_ / "robust";
  const Outcome run = qbeamd("experiment --robustness --out " + out.string());
  ASSERT_EQ(run.status, 0) << run.err;
  EXPECT_NE(run.out.find("\nRobustness: learned on this plant, evaluated on 96 rigs"),
            std::string::npos)
      << run.out;
  const std::string csv = slurp(out / "robustness.csv");
  EXPECT_EQ(csv.rfind("controller,settled,points,median_itae_cm_s2\ntabular,", 0), 0U) << csv;
  EXPECT_NE(csv.find("\npid,96,96,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("\nlqr,96,96,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("\npid_nominal,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("\nlqr_nominal,"), std::string::npos) << csv;
  EXPECT_EQ(csv.find("network_rig"), std::string::npos) << csv;
  EXPECT_EQ(lines(csv), 7);
  // Each controller's run on each rig: the counts above, rig by rig.
  const std::string each = slurp(out / "robustness_runs.csv");
  EXPECT_EQ(each.rfind("controller,viscous_per_s,rolling_cm_s2,servo_time_constant_s,period_s,"
                       "met,settled,settling_time_s,end_stop,itae_cm_s2\n",
                       0),
            0U)
      << each;
  EXPECT_EQ(lines(each), 1 + 6 * 96);
  std::map<std::string, int> met;
  std::istringstream rows(each);
  std::string row;
  std::getline(rows, row);
  while (std::getline(rows, row)) {
    const auto name = row.substr(0, row.find(','));
    std::vector<std::string> cells;
    std::istringstream fields(row);
    for (std::string cell; std::getline(fields, cell, ',');) {
      cells.push_back(cell);
    }
    ASSERT_GE(cells.size(), 9U) << row;
    met[name] += cells[5] == "1" ? 1 : 0;
    if (cells[5] == "1") {
      EXPECT_EQ(cells[6], "1") << row;  // met: settled, in time
      EXPECT_LT(std::stod(cells[7]), std::stod(cells[4]) < 0.1 ? 3.0 : 8.0) << row;
    }
  }
  EXPECT_EQ(met["pid"], 96);
  EXPECT_EQ(met["lqr"], 96);
  // The table's counts of the others are the runs'.
  for (const char* name : {"tabular", "network", "pid_nominal", "lqr_nominal"}) {
    EXPECT_NE(csv.find(std::string("\n") + name + "," + std::to_string(met[name]) + ",96,"),
              std::string::npos)
        << name << " " << met[name] << "\n"
        << csv;
  }
}

TEST_F(Cli, SeedSweepDoesNotDependOnWorkersAndShardsMergeToTheWholeRun) {
  const fs::path one = dir_ / "one";
  const fs::path two = dir_ / "two";
  ASSERT_EQ(qbeamd("experiment --seeds 21-26 --jobs 1 --out " + one.string()).status, 0);
  const Outcome parallel = qbeamd("experiment --seeds 21-26 --jobs 2 --out " + two.string());
  ASSERT_EQ(parallel.status, 0) << parallel.err;
  EXPECT_EQ(slurp(one / "runs.csv"), slurp(two / "runs.csv"));
  EXPECT_EQ(slurp(one / "summary.csv"), slurp(two / "summary.csv"));
  // Progress goes to stderr, the table to stdout.
  EXPECT_NE(parallel.err.find("6 of 6 seeds"), std::string::npos) << parallel.err;
  EXPECT_NE(parallel.out.find("paper tabular"), std::string::npos) << parallel.out;

  // Two shards on stdout, merged: the whole run's summary.
  const Outcome a = qbeamd("experiment --seeds 21-26 --shard 1/2");
  const Outcome b = qbeamd("experiment --seeds 21-26 --shard 2/2");
  ASSERT_EQ(a.status, 0) << a.err;
  ASSERT_EQ(b.status, 0) << b.err;
  std::ofstream(dir_ / "a.csv") << a.out;
  std::ofstream(dir_ / "b.csv") << b.out;
  const fs::path merged = dir_ / "merged";
  const Outcome m = qbeamd("experiment --merge " + (dir_ / "b.csv").string() + " " +
                           (dir_ / "a.csv").string() + " --out " + merged.string());
  ASSERT_EQ(m.status, 0) << m.err;
  EXPECT_EQ(slurp(merged / "summary.csv"), slurp(one / "summary.csv"));
  EXPECT_EQ(slurp(merged / "runs.csv"), slurp(one / "runs.csv"));

  // The same shard twice is refused, naming the seed.
  const Outcome twice =
      qbeamd("experiment --merge " + (dir_ / "a.csv").string() + " " + (dir_ / "a.csv").string());
  EXPECT_EQ(twice.status, 2);
  EXPECT_NE(twice.err.find("seed 21 is in two files"), std::string::npos) << twice.err;
}

TEST_F(Cli, SeedSweepKeyFiguresOnAFixedRange) {
  // Seeds 21-40, held out from the calibration (seeds 1-20): the figures docs/EXPERIMENT.md's table
  // comes from, in its JSON form. On the event integrator (the default); on fixed 1 ms RK4
  // steps the network settled on 13.
  const Outcome run = qbeamd("experiment --seeds 21-40 --json");
  ASSERT_EQ(run.status, 0) << run.err;
  const auto j = nlohmann::json::parse(run.out);
  EXPECT_EQ(j.at("seeds"), 20);
  EXPECT_EQ(j.at("band"), "goal");
  const auto& c = j.at("controllers");
  ASSERT_EQ(c.size(), 4U);
  EXPECT_EQ(c[0].at("controller"), "tabular");
  EXPECT_EQ(c[0].at("settled"), 15);
  EXPECT_EQ(c[1].at("settled"), 14);
  EXPECT_EQ(c[2].at("settled"), 20);  // PID
  EXPECT_EQ(c[3].at("settled"), 20);  // LQR
  EXPECT_EQ(c[2].at("end_stop_runs"), 0);
  EXPECT_EQ(c[3].at("end_stop_runs"), 0);
  EXPECT_EQ(j.at("paper").at("tabular").at("iteration"), 32);
}

TEST_F(Cli, PaperRigKeyFiguresOnAFixedRange) {
  // The paper-rig preset was chosen on seeds 1-20 (examples/paper_rig_search.py, docs/MODEL.md);
  // seeds 21-60 are held out. The goal's figures it meets there: learning trials settled 14 ± 2
  // of 20, tabular settling 32 ± 8 iterations, network 35 ± 8, and the network settled within
  // 21 ± 1.5 cm; the exact counts hold the whole chain (plant, learning, fit) to what was
  // measured.
  const Outcome run = qbeamd("experiment --preset paper-rig --seeds 21-60 --json");
  ASSERT_EQ(run.status, 0) << run.err;
  const auto j = nlohmann::json::parse(run.out);
  EXPECT_EQ(j.at("experiment"), "qbeam experiment: preset paper-rig, seeds 21-60");
  const double trials = j.at("learning_trials_settled").at("median");
  EXPECT_NEAR(trials, 14.0, 2.0);
  const auto& c = j.at("controllers");
  ASSERT_EQ(c[0].at("controller"), "tabular");
  ASSERT_EQ(c[1].at("controller"), "network");
  const double tabular_iteration = c[0].at("settle_iterations").at("median");
  const double network_iteration = c[1].at("settle_iterations").at("median");
  EXPECT_NEAR(tabular_iteration, 32.0, 8.0);
  EXPECT_NEAR(network_iteration, 35.0, 8.0);
  const double network_cm = c[1].at("settled_position_cm").at("median");
  EXPECT_NEAR(network_cm, 21.0, 1.5);
  EXPECT_EQ(c[0].at("settled"), 30);
  EXPECT_EQ(c[1].at("settled"), 28);
  EXPECT_EQ(j.at("network_vs_tabular").at("both_settled"), 24);
  EXPECT_EQ(j.at("network_vs_tabular").at("closer_to_setpoint"), 18);
}

TEST_F(Cli, SeedSweepRefusesBadSeedsShardsAndBands) {
  const auto error_of = [&](const std::string& args) {
    const Outcome run = qbeamd("experiment " + args);
    EXPECT_EQ(run.status, 2) << args;
    return run.err;
  };
  EXPECT_NE(error_of("--seeds 30-21").find("'30-21' is not a seed or an ascending range"),
            std::string::npos);
  EXPECT_NE(error_of("--seeds 1,2,2").find("seed 2 is listed twice"), std::string::npos);
  EXPECT_NE(error_of("--seeds 1-4 --shard 3/2").find("--shard: '3/2' is not K/N"),
            std::string::npos);
  EXPECT_NE(error_of("--seeds 1-4 --band wide").find("--band: 'wide' is not one of"),
            std::string::npos);
  EXPECT_NE(error_of("--shard 1/2").find("need --seeds"), std::string::npos);
  std::ofstream(dir_ / "bad.csv") << "seed,x\n";
  EXPECT_NE(error_of("--merge " + (dir_ / "bad.csv").string()).find("not a qbeam sweep runs file"),
            std::string::npos);
}

TEST_F(Cli, IdealSimulationIsTheRollingBallEquation) {
  const Outcome run = qbeamd("simulate --ideal --x0-cm 5 --angle-deg 2 --seconds 1 --dt-s 0.1");
  ASSERT_EQ(run.status, 0) << run.err;
  std::istringstream in(run.out);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "t_s,position_cm,velocity_cm_s,angle_deg");
  const double a_cm = 5.0 / 7.0 * 981.0 * std::sin(2.0 * M_PI / 180.0);
  int rows = 0;
  while (std::getline(in, line)) {
    double t = 0;
    double x = 0;
    double v = 0;
    double angle = 0;
    ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf", &t, &x, &v, &angle), 4) << line;
    EXPECT_NEAR(x, 5.0 + 0.5 * a_cm * t * t, 1e-6) << line;
    EXPECT_NEAR(v, a_cm * t, 1e-6) << line;
    EXPECT_NEAR(angle, 2.0, 1e-9);
    ++rows;
  }
  EXPECT_EQ(rows, 11);
}

TEST_F(Cli, SimulateFollowsAnAngleProfile) {
  std::ofstream(dir_ / "profile.csv") << "t_s,angle_deg\n0,0\n0.5,3\n";
  const Outcome run = qbeamd("simulate --ideal --x0-cm 10 --seconds 1 --dt-s 0.5 --profile " +
                             (dir_ / "profile.csv").string());
  ASSERT_EQ(run.status, 0) << run.err;
  EXPECT_NE(run.out.find("\n0.5,10,0,0\n"), std::string::npos) << run.out;
  EXPECT_NE(run.out.find(",3\n"), std::string::npos) << run.out;
}

TEST_F(Cli, SimulateRefusesBadInputWithOneLine) {
  for (const char* args :
       {"simulate --x0-cm 50", "simulate --angle-deg 30", "simulate --seconds 0",
        "simulate --dt-s 0", "simulate --profile /nonexistent.csv", "simulate --set plant.x=1"}) {
    const Outcome run = qbeamd(args);
    EXPECT_EQ(run.status, 2) << args;
    EXPECT_EQ(lines(run.err), 1) << args << ": " << run.err;
    EXPECT_TRUE(run.out.empty()) << args;
  }
  std::ofstream(dir_ / "bad.csv") << "t_s,angle_deg\n0,1\nzero,2\n";
  const Outcome run = qbeamd("simulate --profile " + (dir_ / "bad.csv").string());
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("line 3"), std::string::npos) << run.err;
}

TEST_F(Cli, DocsParameterTableIsWhatTheBinaryDeclares) {
  const Outcome run = qbeamd("params --markdown");
  ASSERT_EQ(run.status, 0);
  const std::string doc = slurp(fs::path(qbeam::test::source_dir()) / "docs" / "PARAMETERS.md");
  EXPECT_NE(doc.find(run.out), std::string::npos)
      << "docs/PARAMETERS.md is stale: regenerate with 'qbeamd params --markdown'";
}

TEST_F(Cli, PortsListsTheSerialPortsAsTextAndJson) {
  const Outcome json_run = qbeamd("ports --json");
  ASSERT_EQ(json_run.status, 0) << json_run.err;
  const auto doc = nlohmann::json::parse(json_run.out);
  ASSERT_TRUE(doc.at("ports").is_array());
  for (const auto& port : doc.at("ports")) {
    EXPECT_EQ(port.at("name").get<std::string>().rfind("/dev/", 0), 0U) << port.dump();
    EXPECT_TRUE(port.at("arduino").is_boolean());
    const std::string transport = port.at("transport");
    EXPECT_TRUE(transport == "usb" || transport == "native" || transport == "bluetooth");
  }
  const Outcome text = qbeamd("ports");
  ASSERT_EQ(text.status, 0) << text.err;
  for (const auto& port : doc.at("ports")) {
    EXPECT_NE(text.out.find(port.at("name").get<std::string>()), std::string::npos) << text.out;
  }
}

TEST_F(Cli, CalibrateNamesAPortThatIsNotThere) {
  const Outcome run = qbeamd("calibrate --serial " + (dir_ / "nothing").string() + " --state-dir " +
                             (dir_ / "state").string() + " </dev/null");
  EXPECT_EQ(run.status, 1);
  EXPECT_NE(run.err.find((dir_ / "nothing").string()), std::string::npos) << run.err;
  EXPECT_FALSE(fs::exists(dir_ / "state" / "calibration.json"));
}

TEST_F(Cli, HelpAndVersionExitZero) {
  EXPECT_EQ(qbeamd("--help").status, 0);
  EXPECT_EQ(qbeamd("experiment --help").status, 0);
  const Outcome version = qbeamd("--version");
  EXPECT_EQ(version.status, 0);
  EXPECT_EQ(version.out, std::string(QBEAM_VERSION) + "\n");  // CMake's PROJECT_VERSION
}

}  // namespace
}  // namespace qbeam

namespace qbeam {
namespace {

// qbeamd identify on a simulated rig with known friction and lag: the report names each
// parameter beside its truth, the profile it writes is what experiment and serve then simulate,
// and the same rows given back as a recorded CSV fit to nearly the same values.
TEST_F(Cli, IdentifyWritesAProfileThatExperimentSimulatesAndARecordFitsNearlyTheSame) {
  const fs::path out = dir_ / "identified";
  const std::string truth =
      "--set plant.viscous_friction_per_s=2 plant.coulomb_friction_cm_s2=6 "
      "plant.breakaway_friction_cm_s2=18 plant.servo_time_constant_s=0.07 "
      "plant.servo_rate_limit_deg_s=200";
  Outcome run = qbeamd("identify --duration-s 24 --seed 11 --level-offset-deg 1.5 --out " +
                       out.string() + " --json " + truth);
  ASSERT_EQ(run.status, 0) << run.err;
  const auto doc = nlohmann::json::parse(run.out);
  EXPECT_EQ(nlohmann::json::parse(slurp(out / "identification.json")), doc);
  EXPECT_EQ(doc.at("periods"), 1200);
  EXPECT_EQ(doc.at("validation_start"), 900);
  for (const auto& p : doc.at("parameters")) {
    ASSERT_FALSE(p.at("truth").is_null()) << p.dump();
    EXPECT_NEAR(p.at("value").get<double>(), p.at("truth").get<double>(),
                0.2 * std::abs(p.at("truth").get<double>()))
        << p.dump();
  }
  const auto profile = nlohmann::json::parse(slurp(out / "profile.json"));
  EXPECT_EQ(profile, doc.at("profile"));
  EXPECT_EQ(profile.size(), 6U) << profile.dump();     // every plant.* and sensor.* key fitted
  EXPECT_FALSE(profile.contains("level_offset_deg"));  // a calibration, not the model's
  EXPECT_NE(slurp(out / "identification.svg").find("data-label='predicted'"), std::string::npos);
  EXPECT_EQ(lines(slurp(out / "identification.csv")), 1201);

  // The profile is the plant experiment simulates; --set still wins over it.
  run = qbeamd("experiment --json --plant-profile " + (out / "profile.json").string() +
               " --set plant.servo_time_constant_s=0.09");
  ASSERT_EQ(run.status, 0) << run.err;
  const auto config = nlohmann::json::parse(run.out).at("config");
  EXPECT_DOUBLE_EQ(config.at("plant.viscous_friction_per_s").get<double>(),
                   profile.at("plant.viscous_friction_per_s").get<double>());
  EXPECT_DOUBLE_EQ(config.at("plant.servo_time_constant_s").get<double>(), 0.09);

  // The same rows as a record: the same fit, and no truth to show.
  std::istringstream rows(slurp(out / "identification.csv"));
  std::ofstream record(dir_ / "record.csv");
  record << "t_s,command_deg,position_cm\n";
  std::string line;
  std::getline(rows, line);  // t_s,command_deg,measured_cm,simulated_cm,part
  while (std::getline(rows, line)) {
    const auto third = line.find(',', line.find(',') + 1);
    const auto fourth = line.find(',', third + 1);
    record << line.substr(0, fourth) << '\n';
  }
  record.close();
  run = qbeamd("identify --json --record " + (dir_ / "record.csv").string());
  ASSERT_EQ(run.status, 0) << run.err;
  const auto again = nlohmann::json::parse(run.out);
  ASSERT_EQ(again.at("parameters").size(), doc.at("parameters").size());
  for (std::size_t i = 0; i < doc.at("parameters").size(); ++i) {
    const auto& a = again.at("parameters").at(i);
    const auto& b = doc.at("parameters").at(i);
    EXPECT_TRUE(a.at("truth").is_null());
    // The CSV holds 9 significant digits; that rounding alone moves the fit by up to 1.2 % (the
    // rate limit: each stick, slip and accepted step is a threshold).
    EXPECT_NEAR(a.at("value").get<double>(), b.at("value").get<double>(),
                0.03 * std::abs(b.at("value").get<double>()))
        << b.at("key");
  }
}

TEST_F(Cli, AProfileOrARecordThatIsWrongIsNamed) {
  std::ofstream(dir_ / "bad.json") << R"({"plant.viscous_friction_per_s": 2, "learn.trials": 3})";
  Outcome run = qbeamd("experiment --plant-profile " + (dir_ / "bad.json").string());
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("'learn.trials' is not a plant.* or sensor.* key"), std::string::npos)
      << run.err;
  std::ofstream(dir_ / "text.json") << R"({"plant.viscous_friction_per_s": "2"})";
  run = qbeamd("experiment --plant-profile " + (dir_ / "text.json").string());
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("plant.viscous_friction_per_s: expected a number, got \"2\""),
            std::string::npos)
      << run.err;
  std::ofstream(dir_ / "far.json") << R"({"plant.viscous_friction_per_s": 500})";
  run = qbeamd("experiment --plant-profile " + (dir_ / "far.json").string());
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("plant.viscous_friction_per_s: 500 is outside [0, 100]"),
            std::string::npos)
      << run.err;
  run = qbeamd("serve --http off --plant-profile " + (dir_ / "missing.json").string());
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("--plant-profile: cannot open"), std::string::npos) << run.err;

  std::ofstream(dir_ / "record.csv")
      << "t_s,command_deg,position_cm\n0,0,20\n0.02,0,20\n0.05,0,20\n";
  run = qbeamd("identify --record " + (dir_ / "record.csv").string());
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("line 4: rows must be evenly spaced (0.02 s apart"), std::string::npos)
      << run.err;
  std::ofstream(dir_ / "short.csv") << "t_s,command_deg,position_cm\n0,0,20\n0.02,0,20\n";
  run = qbeamd("identify --record " + (dir_ / "short.csv").string());
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("--record: the record's 2 periods are too few"), std::string::npos)
      << run.err;
  std::ofstream(dir_ / "header.csv") << "time,angle,x\n";
  run = qbeamd("identify --record " + (dir_ / "header.csv").string());
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("expected the header t_s,command_deg,position_cm"), std::string::npos)
      << run.err;
}

}  // namespace
}  // namespace qbeam
