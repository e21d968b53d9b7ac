// The configuration serve runs with: defaults, preset, file, --set, then the options, each bad
// value named; the plant as a kind, not a string.
#include "config/serve_config.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "common/error.hpp"
#include "support/temp_dir.hpp"

namespace qbeam::daemon {
namespace {

using nlohmann::json;

std::string refusal(const json& file, const ServeOptions& options = {}) {
  try {
    (void)build_serve_config(file, options);
  } catch (const UsageError& e) {
    EXPECT_EQ(e.exit_status(), 2);
    return e.what();
  }
  return "accepted";
}

TEST(ServeConfig, TheCommandLineWinsOverTheFileAndTheFileOverThePreset) {
  ServeOptions options;
  options.assignments = {"serve.rt_priority=70", "api.allowed_hosts=bench.local,lab"};
  options.sim_speed = 5.0;
  const ServeConfig config = build_serve_config(
      json{{"preset", "fine"}, {"serve.rt_priority", 60}, {"learn.trials", 7}}, options);
  EXPECT_EQ(config.preset, "fine");
  EXPECT_EQ(config.serve.rt_priority, 70);
  EXPECT_EQ(config.experiment.learn.trials, 7);
  EXPECT_DOUBLE_EQ(config.serve.sim_speed, 5.0);
  EXPECT_EQ(config.allowed_hosts, (std::vector<std::string>{"bench.local", "lab"}));
  EXPECT_EQ(config.plant, PlantKind::kSim);
}

TEST(ServeConfig, TheDaemonLearnsUntilTheGatePassesUnlessToldToStopAfterTheTrials) {
  for (const char* preset : {"paper", "fine"}) {
    ServeOptions options;
    options.preset = preset;
    EXPECT_EQ(build_serve_config(json::object(), options).experiment.learn.until, LearnUntil::kGate)
        << preset;
  }
  EXPECT_EQ(ExperimentConfig{}.learn.until, LearnUntil::kTrials);  // qbeamd experiment's default
  ServeOptions paper;
  paper.assignments = {"learn.until=trials"};
  EXPECT_EQ(build_serve_config(json::object(), paper).experiment.learn.until, LearnUntil::kTrials);
  EXPECT_EQ(build_serve_config(json{{"learn.until", "trials"}}, {}).experiment.learn.until,
            LearnUntil::kTrials);
}

TEST(ServeConfig, ThePlantIsAKindAndTheRigNeedsItsPort) {
  ServeOptions options;
  options.plant = "firmata";
  options.serial = "/dev/ttyACM0";
  EXPECT_EQ(build_serve_config(json::object(), options).plant, PlantKind::kFirmata);
  options.serial.reset();
  EXPECT_NE(refusal(json::object(), options).find("--serial"), std::string::npos);
  EXPECT_EQ(refusal(json{{"plant", "arduino"}}), "plant: 'arduino' is not one of sim, firmata");
}

TEST(ServeConfig, EveryBadInputIsNamed) {
  EXPECT_EQ(refusal(json{{"learn.nonsense", 1}}), "config: unknown key 'learn.nonsense'");
  EXPECT_NE(refusal(json{{"serve.rt_priority", 100}}).find("serve.rt_priority"), std::string::npos);
  EXPECT_NE(refusal(json{{"http", 8080}}).find("http: expected a string"), std::string::npos);
  EXPECT_NE(refusal(json{{"http", "8080"}}).find("ADDRESS:PORT"), std::string::npos);
  EXPECT_NE(refusal(json{{"api.allowed_origins", json::array({1})}}).find("api.allowed_origins"),
            std::string::npos);
  ServeOptions bad_set;
  bad_set.assignments = {"no-equals-sign"};
  EXPECT_NE(refusal(json::object(), bad_set).find("key=value"), std::string::npos);
}

TEST(ServeConfig, AFileValueIsOfItsKeysJsonType) {
  EXPECT_EQ(refusal(json{{"serve.lock_memory", "yes"}}),
            "config: serve.lock_memory: \"yes\" is not true or false");
  EXPECT_EQ(refusal(json{{"serve.lock_memory", 1}}),
            "config: serve.lock_memory: 1 is not true or false");
  EXPECT_EQ(refusal(json{{"learn.trials", "5"}}), "config: learn.trials: \"5\" is not a number");
  EXPECT_EQ(refusal(json{{"serve.after_learning", 3}}),
            "config: serve.after_learning: 3 is not a string");
  EXPECT_EQ(build_serve_config(json{{"serve.lock_memory", false}}, {}).serve.lock_memory, false);
  // The command line's text keeps its spellings: --set serve.lock_memory=off.
  ServeOptions options;
  options.assignments = {"serve.lock_memory=off"};
  EXPECT_FALSE(build_serve_config(json::object(), options).serve.lock_memory);
}

TEST(ServeConfig, AKeyGivenTwiceInTheFileIsRefused) {
  const auto file = std::filesystem::temp_directory_path() / "qbeam-duplicate-key.json";
  std::ofstream(file) << R"({"learn.trials": 20, "serve.rt_priority": 80, "learn.trials": 5})";
  ServeOptions options;
  options.config_file = file.string();
  try {
    (void)build_serve_config(options);
    ADD_FAILURE() << "accepted";
  } catch (const UsageError& e) {
    EXPECT_EQ(std::string(e.what()),
              "--config: " + file.string() + ": key 'learn.trials' is given twice");
  }
  std::filesystem::remove(file);
}

// A plant profile (qbeamd identify's) is the simulated plant: over the config file, under --set.
TEST(ServeConfig, APlantProfileSitsBetweenTheFileAndTheCommandLine) {
  const auto file = std::filesystem::temp_directory_path() / "qbeam-plant-profile.json";
  std::ofstream(file) << R"({"plant.viscous_friction_per_s": 2.5, "sensor.noise_cm": 0.2,
                            "plant.servo_time_constant_s": 0.08})";
  ServeOptions options;
  options.plant_profile = file.string();
  options.assignments = {"plant.servo_time_constant_s=0.09"};
  const ServeConfig config = build_serve_config(
      json{{"plant.viscous_friction_per_s", 7}, {"plant.coulomb_friction_cm_s2", 12}}, options);
  EXPECT_DOUBLE_EQ(config.experiment.plant.viscous_friction_per_s, 2.5);
  EXPECT_DOUBLE_EQ(config.experiment.plant.coulomb_friction_m_s2, 0.12);  // the file's
  EXPECT_DOUBLE_EQ(config.experiment.sensor.noise_m, 0.002);
  EXPECT_DOUBLE_EQ(config.experiment.plant.servo_time_constant_s, 0.09);  // --set wins
  std::ofstream(file) << R"({"serve.rt_priority": 70})";
  EXPECT_EQ(refusal(json::object(), options),
            "--plant-profile: " + file.string() +
                ": 'serve.rt_priority' is not a plant.* or sensor.* key (see 'qbeamd params')");
  std::filesystem::remove(file);
}

// A rig with neither a profile nor a commissioning gets the LQR for any rig; with either it gets
// the LQR of its own model; a key given wins; the simulated plant is the model.
TEST(ServeConfig, ARigWithoutAModelOfItsOwnGetsTheLqrForAnyRig) {
  ServeOptions rig;
  rig.plant = "firmata";
  rig.serial = "/dev/qbeam-arduino";
  rig.state_dir = (std::filesystem::temp_directory_path() / "qbeam-no-commissioning").string();
  const ServeConfig unidentified = build_serve_config(json::object(), rig);
  EXPECT_TRUE(unidentified.unidentified_rig);
  EXPECT_DOUBLE_EQ(unidentified.experiment.lqr.design_viscous_friction_per_s, 0.5);
  EXPECT_DOUBLE_EQ(unidentified.experiment.lqr.angle_scale_fraction, 2.0);
  EXPECT_DOUBLE_EQ(unidentified.experiment.lqr.error_clip_m, 0.05);
  EXPECT_DOUBLE_EQ(
      build_serve_config(json{{"lqr.error_clip_cm", 4}}, rig).experiment.lqr.error_clip_m, 0.04);
  ServeOptions told = rig;
  told.assignments = {"lqr.design_viscous_friction_per_s=0"};
  EXPECT_DOUBLE_EQ(
      build_serve_config(json::object(), told).experiment.lqr.design_viscous_friction_per_s, 0.0);

  const auto profile = std::filesystem::temp_directory_path() / "qbeam-rig-profile.json";
  std::ofstream(profile) << R"({"plant.viscous_friction_per_s": 2.5})";
  ServeOptions profiled = rig;
  profiled.plant_profile = profile.string();
  const ServeConfig identified = build_serve_config(json::object(), profiled);
  EXPECT_FALSE(identified.unidentified_rig);
  EXPECT_DOUBLE_EQ(identified.experiment.lqr.design_viscous_friction_per_s, 0.0);
  EXPECT_DOUBLE_EQ(identified.experiment.lqr.error_clip_m, 0.03);
  std::filesystem::remove(profile);

  const ServeConfig simulated = build_serve_config(json::object(), ServeOptions{});
  EXPECT_FALSE(simulated.unidentified_rig);
  EXPECT_DOUBLE_EQ(simulated.experiment.lqr.angle_scale_fraction, 1.0);
}

// The agent socket: <state_dir>/agent.sock; a default too long for a Unix socket leaves serve
// without one, saying why; a path given that is too long is refused, naming it.
TEST(ServeConfig, TheAgentSocketsDefaultTooLongLeavesItOffAndAGivenOneIsRefused) {
  ServeOptions options;
  options.state_dir = "/tmp/qbeam-state";
  EXPECT_EQ(build_serve_config(json::object(), options).agent_socket,
            "/tmp/qbeam-state/agent.sock");
  options.state_dir = "/tmp/" + std::string(120, 'd');
  const ServeConfig deep = build_serve_config(json::object(), options);
  EXPECT_EQ(deep.agent_socket, "off");
  EXPECT_NE(deep.agent_socket_unavailable.find("no agent can connect"), std::string::npos);
  EXPECT_EQ(refusal(json{{"agent_socket", "/tmp/" + std::string(120, 's')}}, ServeOptions{})
                .find("agent_socket: '/tmp/"),
            0U);
  EXPECT_EQ(refusal(json{{"agent.fallback", "tabular"}}, ServeOptions{}),
            "agent.fallback: 'tabular' is not one of lqr, pid, idle");
}

using CommissionedRig = test::TempDirTest;

TEST_F(CommissionedRig, TheRigsDaemonRunsItsPresetSeedAndProfileUnlessToldOtherwise) {
  std::filesystem::create_directories(dir_ / "commissioning");
  std::ofstream(dir_ / "commissioning" / "serve.json")
      << R"({"preset": "fine", "seed": 17, "mode": "network",
             "profile": {"plant.viscous_friction_per_s": 2.5, "sensor.noise_cm": 0.2}})";
  ServeOptions rig;
  rig.plant = "firmata";
  rig.serial = "/dev/qbeam-arduino";
  rig.state_dir = dir_.string();
  const ServeConfig commissioned = build_serve_config(json::object(), rig);
  EXPECT_EQ(commissioned.preset, "fine");
  EXPECT_EQ(commissioned.experiment.run.seed, 17);
  EXPECT_DOUBLE_EQ(commissioned.experiment.plant.viscous_friction_per_s, 2.5);
  EXPECT_DOUBLE_EQ(commissioned.experiment.sensor.noise_m, 0.002);
  EXPECT_EQ(commissioned.commissioned, (dir_ / "commissioning" / "serve.json").string());
  EXPECT_EQ(commissioned.serve.after_learning, Mode::kNetwork);
  EXPECT_FALSE(commissioned.unidentified_rig);
  EXPECT_DOUBLE_EQ(commissioned.experiment.lqr.design_viscous_friction_per_s, 0.0);
  std::ofstream(dir_ / "commissioning" / "serve.json")
      << R"({"preset": "paper", "mode": "tabular", "profile": {}})";
  EXPECT_EQ(build_serve_config(json::object(), rig).serve.after_learning, Mode::kTabular);
  std::ofstream(dir_ / "commissioning" / "serve.json")
      << R"({"preset": "fine", "seed": 17, "mode": "network",
             "profile": {"plant.viscous_friction_per_s": 2.5, "sensor.noise_cm": 0.2}})";

  // A preset, a profile or a key given says otherwise; the simulated plant is not the rig.
  ServeOptions told = rig;
  told.preset = "paper";
  told.assignments = {"plant.viscous_friction_per_s=3"};
  const ServeConfig overridden = build_serve_config(json::object(), told);
  EXPECT_EQ(overridden.preset, "paper");
  EXPECT_DOUBLE_EQ(overridden.experiment.plant.viscous_friction_per_s, 3.0);
  EXPECT_DOUBLE_EQ(overridden.experiment.sensor.noise_m, 0.002);  // still the rig's
  EXPECT_EQ(build_serve_config(json{{"preset", "paper"}}, rig).preset, "paper");
  ServeOptions sim;
  sim.state_dir = dir_.string();
  const ServeConfig simulated = build_serve_config(json::object(), sim);
  EXPECT_EQ(simulated.preset, "paper");
  EXPECT_TRUE(simulated.commissioned.empty());

  // A file that does not read stops the rig's daemon, naming it.
  std::ofstream(dir_ / "commissioning" / "serve.json") << R"({"preset": "fine"})";
  EXPECT_NE(refusal(json::object(), rig)
                .find("commissioned rig: " + (dir_ / "commissioning" / "serve.json").string() +
                      R"(: expected {"preset": NAME, "profile")"),
            std::string::npos)
      << refusal(json::object(), rig);
  std::ofstream(dir_ / "commissioning" / "serve.json")
      << R"({"preset": "fine", "profile": {"serve.rt_priority": 70}})";
  EXPECT_NE(refusal(json::object(), rig).find("'serve.rt_priority' is not a plant.* or sensor.*"),
            std::string::npos)
      << refusal(json::object(), rig);
}

TEST(ServeConfig, AnApiBeyondLoopbackWithoutATokenIsAUsageError) {
  EXPECT_NE(refusal(json{{"http", "0.0.0.0:8080"}}).find("needs a token"), std::string::npos);
  EXPECT_EQ(refusal(json{{"http", "127.0.0.1:8080"}}), "accepted");
  EXPECT_EQ(refusal(json{{"http", "[::1]:8080"}}), "accepted");
}

TEST(ServeConfig, ListenAddressesParseAsWritten) {
  EXPECT_EQ(parse_listen_address("127.0.0.1:8080"), std::make_pair(std::string("127.0.0.1"), 8080));
  EXPECT_EQ(parse_listen_address("[::1]:0"), std::make_pair(std::string("::1"), 0));
  EXPECT_FALSE(parse_listen_address("localhost"));
  EXPECT_FALSE(parse_listen_address("host:65536"));
  EXPECT_FALSE(parse_listen_address(":80"));
}

}  // namespace
}  // namespace qbeam::daemon
