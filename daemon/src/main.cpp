// qbeamd: the ball-and-beam Q-learning daemon and its offline tools.
#include <CLI/CLI.hpp>
#include <iostream>

#include "cli_reference.hpp"
#include "commands/calibrate.hpp"
#include "commands/commission.hpp"
#include "commands/deploy.hpp"
#include "commands/experiment.hpp"
#include "commands/identify.hpp"
#include "commands/params.hpp"
#include "commands/ports.hpp"
#include "commands/sweep.hpp"
#include "common/log.hpp"
#include "config/serve_config.hpp"
#include "plant/plant.hpp"
#include "qbeam/core/experiment_config.hpp"
#include "serve/serve.hpp"

namespace {

constexpr const char* kVersion = QBEAM_VERSION;  // CMake's PROJECT_VERSION

/// `qbeamd ports` and `qbeamd calibrate`.
struct RigCommands {
  bool ports_json = false;
  CLI::App* ports = nullptr;
  qbeam::daemon::CalibrateOptions calibrate;
  CLI::App* calibrate_cmd = nullptr;
};

void add_rig_commands(CLI::App& app, RigCommands& rig) {
  rig.ports = app.add_subcommand("ports",
                                 "List serial ports with USB VID:PID and product; Arduinos marked");
  rig.ports->add_flag("--json", rig.ports_json, "As JSON");
  rig.calibrate_cmd = app.add_subcommand(
      "calibrate", "Walk through the rig's calibration (sensor ends, level, servo direction)");
  auto* cal = rig.calibrate_cmd;
  cal->add_option("--serial", rig.calibrate.serial, "The rig's serial port")->required();
  cal->add_option("--config", rig.calibrate.config_file, "The daemon's config file (rig.* keys)");
  cal->add_option("--state-dir", rig.calibrate.state_dir,
                  "Where calibration.json is saved (default $STATE_DIRECTORY, else ./state)");
  cal->add_option("--set", rig.calibrate.assignments, "Override a parameter, key=value")
      ->take_all();
  cal->add_flag("--by-tilt", rig.calibrate.by_tilt,
                "The rig finds the rail's ends and the servo's direction itself, tilting the ball "
                "onto each end stop");
  cal->add_flag("--keep-linkage", rig.calibrate.keep_linkage,
                "With --by-tilt: keep the saved (or default) level and linkage ratio, ask nothing")
      ->needs("--by-tilt");
}

/// `deploy`: an experiment's Q and network into a running daemon, through its API.
CLI::App* add_deploy_command(CLI::App& app, qbeam::daemon::DeployOptions& deploy) {
  auto* cmd = app.add_subcommand(
      "deploy", "Put what qbeamd experiment --out DIR learned into a running daemon (a rig's)");
  cmd->add_option("dir", deploy.from_dir, "The experiment's --out directory (q.json, network.json)")
      ->required();
  cmd->add_option("--to", deploy.to_url, "The daemon's API")->capture_default_str();
  cmd->add_option("--token-file", deploy.token_file,
                  "File holding the daemon's bearer token (or set QBEAM_API_TOKEN)");
  cmd->add_option("--mode", deploy.mode,
                  "The mode to drive with once installed: network, tabular or none")
      ->capture_default_str();
  cmd->add_flag("--accept-failed-gate", deploy.accept_failed_gate,
                "Drive with the controller even if it failed the daemon's gate");
  cmd->add_option("--timeout-s", deploy.timeout_s, "Per request (the gate runs inside each)")
      ->capture_default_str();
  cmd->footer(
      "Each upload is tested by the daemon's gate on its plant model (its --plant-profile): a "
      "mode that would drive a controller that failed is not set.");
  return cmd;
}

/// `qbeamd completion bash` and the hidden `qbeamd manual` (the build's qbeamd.1).
struct ReferenceCommands {
  std::string shell;
  CLI::App* completion = nullptr;
  CLI::App* manual = nullptr;
};

void add_reference_commands(CLI::App& app, ReferenceCommands& reference) {
  reference.completion = app.add_subcommand(
      "completion", "Print a shell completion script: source <(qbeamd completion bash)");
  reference.completion->add_option("shell", reference.shell, "The shell (bash)")
      ->required()
      ->check(CLI::IsMember({"bash"}));
  // Not a command people need: the build prints the manual page with it.
  reference.manual = app.add_subcommand("manual", "Print the qbeamd(1) manual page")->group("");
}

int run_reference_command(const CLI::App& app, const ReferenceCommands& reference) {
  if (reference.manual->parsed()) {
    qbeam::daemon::print_man_page(app, kVersion, std::cout);
    return 0;
  }
  std::vector<std::string> presets;
  for (const auto& p : qbeam::presets()) {
    presets.emplace_back(p.name);
  }
  const qbeam::daemon::OptionChoices choices{
      {"--preset", presets},
      {"--plant", {qbeam::daemon::kPlantKindNames.begin(), qbeam::daemon::kPlantKindNames.end()}},
      {"--band", {"goal", "tight", "wide-tabular", "ball"}}};
  qbeam::daemon::print_bash_completion(app, choices, std::cout);
  return 0;
}

/// `experiment`: one seed, or many (--seeds, --shard, --merge).
CLI::App* add_experiment_command(CLI::App& app, qbeam::daemon::ExperimentOptions& experiment,
                                 qbeam::daemon::SweepCommandOptions& sweep,
                                 std::string& experiment_profile) {
  auto* exp_cmd = app.add_subcommand(
      "experiment", "Run the paper's protocol on the simulated plant, faster than real time");
  exp_cmd
      ->add_option("--preset", experiment.preset,
                   "Learning setup: paper, fine, light-friction, paper-rig")
      ->capture_default_str();
  exp_cmd
      ->add_option("--set", experiment.assignments,
                   "Override a parameter, key=value in its unit (see 'qbeamd params')")
      ->take_all();
  exp_cmd->add_option("--plant-profile", experiment_profile,
                      "A plant profile (JSON of plant.* and sensor.* keys, as qbeamd identify "
                      "writes): the simulated plant's parameters, before --set");
  exp_cmd->add_flag("--json", experiment.json, "Print result.json on stdout instead of the report");
  exp_cmd->add_option("--out", experiment.out_dir,
                      "Write the paper's Figs. 5-9 (SVG and CSV) and result.json into this "
                      "directory; with --seeds, runs.csv, summary.csv and summary.json");
  exp_cmd->add_flag("--robustness", experiment.robustness,
                    "Also evaluate every controller on the 96 rigs of the robustness grid "
                    "(docs/MODEL.md) and print the table");
  exp_cmd->add_option("--figure-style", experiment.figure_style,
                      "With --out: a CSS file added to the figures' stylesheet (its rules win)");
  auto* seeds_opt = exp_cmd->add_option(
      "--seeds", sweep.seeds,
      "Learn and test on many seeds (21-220, 1,4,9-12) and print Table 3 as a distribution");
  exp_cmd->add_option("--seed", experiment.seed, "Seed of every random stream (default 1)")
      ->excludes(seeds_opt);
  exp_cmd->add_option("--jobs", sweep.jobs, "With --seeds: worker threads (default: one per core)")
      ->check(CLI::Range(1, 1024));
  exp_cmd->add_option("--shard", sweep.shard,
                      "With --seeds: run the K-th of N slices (K/N) and write its runs.csv");
  exp_cmd->add_option("--merge", sweep.merge, "Join the shards' runs.csv files and print the table")
      ->excludes(seeds_opt);
  exp_cmd
      ->add_option("--band", sweep.band,
                   "With --seeds: goal (default), tight, wide-tabular (the paper's wider "
                   "zone for the tabular controller), or ball (tight, on the simulated ball's "
                   "true position)")
      ->capture_default_str();

  return exp_cmd;
}

/// `identify`: the model fitted to an excitation on the simulated plant, or to a recorded CSV.
CLI::App* add_identify_command(CLI::App& app, qbeam::daemon::IdentifyCommandOptions& identify) {
  auto* cmd = app.add_subcommand(
      "identify", "Fit the plant model's parameters to an excitation and write a plant profile");
  cmd->add_option("--set", identify.assignments,
                  "The model's parameters, key=value: the simulated rig's, or with --record "
                  "or --serial where the fit starts (and rig.* keys with --serial)")
      ->take_all();
  cmd->add_option("--level-offset-deg", identify.level_offset_deg,
                  "The simulated beam's angle when level is commanded")
      ->capture_default_str();
  cmd->add_option("--duration-s", identify.duration_s, "Length of the excitation, 12-3600 s")
      ->capture_default_str();
  cmd->add_option("--period-s", identify.period_s, "Control period of the excitation")
      ->capture_default_str();
  cmd->add_option("--seed", identify.seed, "Seed of the excitation and the sensor noise");
  cmd->add_option("--record", identify.record,
                  "Fit this CSV of t_s,command_deg,position_cm (one row per period) instead");
  cmd->add_option("--serial", identify.serial,
                  "Run the excitation on the rig on this port (an Arduino with StandardFirmata) "
                  "and fit what it recorded; the profile goes to the state directory's "
                  "identification/ unless --out says otherwise");
  cmd->add_option("--config", identify.config_file,
                  "With --serial: the daemon's config file (rig.* keys, state_dir)");
  cmd->add_option("--state-dir", identify.state_dir,
                  "With --serial: where calibration.json is and the profile goes (default "
                  "$STATE_DIRECTORY, else ./state)");
  cmd->add_option("--out", identify.out_dir,
                  "Write profile.json, identification.json, identification.csv and "
                  "identification.svg into this directory");
  cmd->add_flag("--json", identify.json, "Print identification.json instead of the report");
  return cmd;
}

/// `commission`: from a calibrated rig to a learned controller holding its ball.
CLI::App* add_commission_command(CLI::App& app, qbeam::daemon::CommissionOptions& commission) {
  auto* cmd = app.add_subcommand(
      "commission",
      "On a calibrated rig, with nobody touching it: identify it, learn on its profile until a "
      "controller passes the gate, deploy, and verify that it holds the ball");
  cmd->add_option("--serial", commission.serial,
                  "The rig's port (an Arduino with StandardFirmata), e.g. /dev/qbeam-arduino")
      ->required();
  cmd->add_option("--config", commission.config_file,
                  "The daemon's config file (rig.* keys, state_dir, api_token_file)");
  cmd->add_option("--state-dir", commission.state_dir,
                  "Where calibration.json is and the commissioned rig goes (default "
                  "$STATE_DIRECTORY, else ./state)");
  cmd->add_option("--seed", commission.seed, "Seed of the excitation and the learning");
  cmd->add_option("--duration-s", commission.duration_s,
                  "Length of each identification record, 12-3600 s")
      ->capture_default_str();
  cmd->add_option("--attempts", commission.attempts,
                  "Identification records at most, when one fits poorly")
      ->capture_default_str();
  cmd->add_option("--preset", commission.preset,
                  "Learn with this preset only (default: paper, then fine if paper's controllers "
                  "fail the gate on the rig's profile)");
  cmd->add_option("--hold-s", commission.hold_s,
                  "The verification's last part: the ball held in the goal state this long")
      ->capture_default_str();
  cmd->add_option("--set", commission.assignments,
                  "Override a parameter of the rig's daemon, key=value (rig.*, serve.* and "
                  "experiment keys; see 'qbeamd params')")
      ->take_all();
  return cmd;
}

/// `serve`: the daemon.
CLI::App* add_serve_command(CLI::App& app, qbeam::daemon::ServeOptions& serve) {
  auto* serve_cmd = app.add_subcommand(
      "serve", "Run the real-time control loop on the simulated plant or the rig until SIGTERM");
  serve_cmd->add_option("--config", serve.config_file,
                        R"(JSON object of "preset", "state_dir" and parameter keys)");
  serve_cmd->add_option("--preset", serve.preset,
                        "Learning setup: paper, fine, light-friction, paper-rig");
  serve_cmd->add_option("--state-dir", serve.state_dir,
                        "Where Q and the network persist (default $STATE_DIRECTORY, else ./state)");
  serve_cmd->add_option("--sim-speed", serve.sim_speed,
                        "Plant time runs this many times faster than the wall clock");
  serve_cmd->add_option("--http", serve.http,
                        "Address and port of the API and dashboard (default 127.0.0.1:8080; "
                        "port 0 = any free one), or off");
  serve_cmd->add_option("--token-file", serve.token_file,
                        "File holding the bearer token for mutating API requests "
                        "(or set QBEAM_API_TOKEN)");
  serve_cmd->add_option("--web-dir", serve.web_dir, "Directory of the dashboard's files");
  serve_cmd->add_option("--plant", serve.plant,
                        "sim (default) or firmata: an Arduino with StandardFirmata on --serial");
  serve_cmd->add_option("--serial", serve.serial,
                        "The rig's serial port, e.g. /dev/ttyACM0 or /dev/qbeam-arduino");
  serve_cmd->add_option("--plant-profile", serve.plant_profile,
                        "A plant profile (JSON of plant.* and sensor.* keys, as qbeamd identify "
                        "writes): the simulated plant's parameters, after --config, before --set");
  serve_cmd->footer(
      "Every key (experiment and serve.*) with unit, default and bounds: qbeamd params.\n"
      "Configuration order: defaults, preset, --config file, --set, --sim-speed/--state-dir.");
  serve_cmd
      ->add_option("--set", serve.assignments,
                   "Override a parameter, key=value (serve.* keys too; see 'qbeamd params')")
      ->take_all();
  return serve_cmd;
}

int run(int argc, char** argv) {
  CLI::App app{"qbeamd: learns to balance a ball on a beam (Q-learning, policy network)"};
  app.set_version_flag("--version", kVersion);
  app.require_subcommand(1);

  qbeam::daemon::ExperimentOptions experiment;
  qbeam::daemon::SweepCommandOptions sweep;
  std::string experiment_profile;
  auto* exp_cmd = add_experiment_command(app, experiment, sweep, experiment_profile);

  qbeam::daemon::IdentifyCommandOptions identify;
  auto* identify_cmd = add_identify_command(app, identify);

  qbeam::daemon::SimulateOptions simulate;
  auto* sim_cmd =
      app.add_subcommand("simulate", "Print an open-loop trajectory of the plant model as CSV");
  sim_cmd->add_option("--x0-cm", simulate.x0_cm, "Where the ball rests at t = 0")
      ->capture_default_str();
  sim_cmd->add_option("--angle-deg", simulate.angle_deg, "Constant commanded beam angle")
      ->capture_default_str();
  sim_cmd->add_option("--profile", simulate.profile,
                      "CSV of t_s,angle_deg: the commanded angle from each time on");
  sim_cmd->add_option("--seconds", simulate.seconds, "Duration")->capture_default_str();
  sim_cmd->add_option("--dt-s", simulate.dt_s, "Output sample interval")->capture_default_str();
  sim_cmd->add_flag("--ideal", simulate.ideal,
                    "No friction, servo lag, noise or quantisation: the bare rolling ball");
  sim_cmd->add_option("--seed", simulate.seed, "Seed of the sensor noise");
  sim_cmd->add_option("--set", simulate.assignments, "Override a parameter, key=value")->take_all();

  qbeam::daemon::ServeOptions serve;
  auto* serve_cmd = add_serve_command(app, serve);

  qbeam::daemon::DeployOptions deploy;
  auto* deploy_cmd = add_deploy_command(app, deploy);
  qbeam::daemon::CommissionOptions commission;
  auto* commission_cmd = add_commission_command(app, commission);

  RigCommands rig;
  add_rig_commands(app, rig);

  bool markdown = false;
  auto* params_cmd =
      app.add_subcommand("params", "List every parameter with unit, default, bounds");
  params_cmd->add_flag("--markdown", markdown, "As the Markdown table of docs/PARAMETERS.md");

  ReferenceCommands reference;
  add_reference_commands(app, reference);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "qbeamd: error: " << e.what() << " (see qbeamd --help)\n";
    return 2;
  }

  try {
    if (exp_cmd->parsed() && !experiment_profile.empty()) {
      auto profile = qbeam::daemon::plant_profile_assignments(experiment_profile);
      profile.insert(profile.end(), experiment.assignments.begin(), experiment.assignments.end());
      experiment.assignments = std::move(profile);
    }
    if (identify_cmd->parsed()) {
      return qbeam::daemon::run_identify_command(identify, std::cout);
    }
    if (exp_cmd->parsed()) {
      if (!sweep.seeds.empty() || !sweep.merge.empty()) {
        sweep.preset = experiment.preset;
        sweep.assignments = experiment.assignments;
        sweep.out_dir = experiment.out_dir;
        sweep.json = experiment.json;
        return qbeam::daemon::run_sweep_command(sweep, std::cout, std::cerr);
      }
      if (!sweep.shard.empty() || sweep.jobs != 0 || sweep.band != "goal") {
        throw qbeam::daemon::UsageError{"--shard, --jobs and --band need --seeds"};
      }
      if (!experiment.figure_style.empty() && experiment.out_dir.empty()) {
        throw qbeam::daemon::UsageError{"--figure-style needs --out (the figures' directory)"};
      }
      return qbeam::daemon::run_experiment_command(experiment, std::cout);
    }
    if (sim_cmd->parsed()) {
      return qbeam::daemon::run_simulate_command(simulate, std::cout);
    }
    if (serve_cmd->parsed()) {
      return qbeam::daemon::run_serve_command(serve);
    }
    if (commission_cmd->parsed()) {
      return qbeam::daemon::run_commission_command(commission, std::cout);
    }
    if (deploy_cmd->parsed()) {
      return qbeam::daemon::run_deploy_command(deploy, std::cout);
    }
    if (rig.ports->parsed()) {
      return qbeam::daemon::run_ports_command(rig.ports_json, std::cout);
    }
    if (rig.calibrate_cmd->parsed()) {
      return qbeam::daemon::run_calibrate_command(rig.calibrate, std::cin, std::cout);
    }
    if (reference.completion->parsed() || reference.manual->parsed()) {
      return run_reference_command(app, reference);
    }
    return qbeam::daemon::run_params_command(markdown, std::cout);
  } catch (const qbeam::daemon::Error& e) {
    // "qbeamd: error: …" on a terminal; at error priority (<3>) under journald.
    qbeam::daemon::log(qbeam::daemon::kLogErr, std::string("error: ") + e.what());
    return e.exit_status();
  } catch (const std::exception& e) {
    qbeam::daemon::log(qbeam::daemon::kLogErr, std::string("error: ") + e.what());
    return 1;
  }
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::cerr << "qbeamd: error: " << e.what() << "\n";
  } catch (...) {
    std::cerr << "qbeamd: error: unknown failure\n";
  }
  return 1;
}
