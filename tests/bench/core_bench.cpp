// Speed of what the control loop and the offline runner call. Targets (docs/BENCH.md, "Targets at a
// glance"): the whole 20-trial paper protocol in under 50 ms on one core; a 1-10-1 network forward
// under 100 ns.
#include <benchmark/benchmark.h>

#include <array>

#include "qbeam/core/experiment.hpp"
#include "qbeam/core/network_controller.hpp"
#include "qbeam/core/simulated_rig.hpp"
#include "qbeam/core/trial_learner.hpp"

namespace qbeam {
namespace {

void BM_PlantStep(benchmark::State& state) {
  BallBeamModel model{BallBeamParams{}};
  BallBeamState s;
  s.position_m = 0.05;
  model.set_state(s);
  double command = 0.1;
  for (auto _ : state) {
    model.step(0.001, command);
    command =
        model.state().position_m > 0.3 ? -0.1 : (model.state().position_m < 0.1 ? 0.1 : command);
    benchmark::DoNotOptimize(model.state());
  }
}
BENCHMARK(BM_PlantStep);

/// One paper period of the simulated rig: /0 the event integrator (the default), /1 fixed RK4
/// steps of 1 ms (plant.integrator = rk4).
void BM_RigPeriodPaper(benchmark::State& state) {
  BallBeamParams plant;
  plant.integrator = state.range(0) == 0 ? Integrator::kEvents : Integrator::kRk4;
  SimulatedRig rig(plant, SensorParams{}, 1);
  rig.place_ball(0.05);
  double command = 0.1;
  for (auto _ : state) {
    rig.advance(0.3192, command);
    const double x = rig.measure().position_m;
    command = x > 0.3 ? -0.1 : (x < 0.1 ? 0.1 : command);
    benchmark::DoNotOptimize(x);
  }
}
BENCHMARK(BM_RigPeriodPaper)->Arg(0)->Arg(1);

void BM_LearnerStep(benchmark::State& state) {
  ExperimentConfig config;
  if (state.range(0) == 1) {
    (void)apply_preset(config, "fine");
  }
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  QAgent agent(space.states(), space.actions(), config.learn, 1);
  TrialLearner learner(space, agent, config.learn);
  Rng rng(3);
  learner.begin_trial(0);
  for (auto _ : state) {
    const Observation obs{0.0, rng.uniform(0.0, 0.4), rng.uniform(-0.1, 0.1)};
    benchmark::DoNotOptimize(learner.step(obs));
    if (learner.ended() != TrialEnd::kRunning) {
      learner.begin_trial(1);
    }
  }
  state.SetLabel(state.range(0) == 1 ? "fine" : "paper");
}
BENCHMARK(BM_LearnerStep)->Arg(0)->Arg(1);

void BM_NetworkForward(benchmark::State& state) {
  const auto inputs = static_cast<int>(state.range(0));
  Mlp net(inputs, 10);
  Rng rng(1);
  net.initialise(rng);
  for (int i = 0; i < inputs; ++i) {
    net.set_input_range(i, -1.0, 1.0);
  }
  std::array<double, 2> x{0.3, -0.2};
  for (auto _ : state) {
    benchmark::DoNotOptimize(x);
    benchmark::DoNotOptimize(
        net.forward(std::span<const double>(x.data(), static_cast<std::size_t>(inputs))));
  }
  state.SetLabel(std::to_string(inputs) + "-10-1");
}
BENCHMARK(BM_NetworkForward)->Arg(1)->Arg(2);

// The paper protocol on the event integrator (range 0, the default) and on fixed RK4 steps
// (range 1).
void BM_PaperProtocol(benchmark::State& state) {
  ExperimentConfig config;
  config.plant.integrator = state.range(0) == 0 ? Integrator::kEvents : Integrator::kRk4;
  int settled = 0;
  for (auto _ : state) {
    const ExperimentResult result = run_experiment(config);
    settled = result.settled_trials;
    benchmark::DoNotOptimize(result.q.data());
  }
  state.counters["settled_trials"] = settled;
}
BENCHMARK(BM_PaperProtocol)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// The fine preset with its network refinement (range 1) and without it (range 0): the 800
// trials, value iteration, the fit and the evaluations are the same in both.
void BM_FineProtocol(benchmark::State& state) {
  ExperimentConfig config;
  (void)apply_preset(config, "fine");
  if (state.range(0) == 0) {
    config.net.refine_generations = 0;
  }
  for (auto _ : state) {
    benchmark::DoNotOptimize(run_experiment(config).q.data());
  }
  state.SetLabel(state.range(0) == 0 ? "without the network's refinement" : "as the preset");
}
BENCHMARK(BM_FineProtocol)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->Iterations(2);

}  // namespace
}  // namespace qbeam

BENCHMARK_MAIN();
