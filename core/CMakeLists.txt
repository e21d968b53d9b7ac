# core/: pure computation, no I/O, no threads. One library per concept folder, each exposing
# only its own headers (<concept>/include/qbeam/core/*.hpp), so that a concept can include what
# it links and nothing above it. The order below is the layering:
#   base <- plant <- control <- learning <- experiment
#   base <- network <- experiment;  plant, control <- identification
# qbeam::core is all of them, for the daemon and the tests.
function(qbeam_core_concept concept)
  cmake_parse_arguments(C "" "" "SOURCES;DEPENDS" ${ARGN})
  list(TRANSFORM C_SOURCES PREPEND ${concept}/src/)
  add_library(qbeam_core_${concept} STATIC ${C_SOURCES})
  add_library(qbeam::core_${concept} ALIAS qbeam_core_${concept})
  target_include_directories(qbeam_core_${concept} PUBLIC
                             ${CMAKE_CURRENT_SOURCE_DIR}/${concept}/include)
  target_link_libraries(qbeam_core_${concept} PUBLIC ${C_DEPENDS})
  qbeam_set_warnings(qbeam_core_${concept})
endfunction()

# Units and their conversions, the parameter registry, the seeded random source.
qbeam_core_concept(base SOURCES params.cpp random.cpp DEPENDS Eigen3::Eigen)
# The ball-and-beam model (eq. 1-3), its contact events, the sensor, the simulated rig, the
# linearisation.
qbeam_core_concept(plant
  SOURCES ball_beam_events.cpp ball_beam_model.cpp linear_model.cpp sensor_model.cpp
          simulated_rig.cpp
  DEPENDS qbeam::core_base)
# The Controller interface, the observer, LQR and PID, step-response metrics.
qbeam_core_concept(control
  SOURCES ball_observer.cpp controller.cpp lqr_controller.cpp pid_controller.cpp
          step_metrics.cpp
  DEPENDS qbeam::core_plant)
# The paper's Q-learning (eq. 4-7): grids, the learning space, the agent, trials, the policy.
qbeam_core_concept(learning
  SOURCES grid.cpp learning_space.cpp policy.cpp q_agent.cpp trial_learner.cpp
  DEPENDS qbeam::core_control)
# The feed-forward network and its fit to a policy.
qbeam_core_concept(network SOURCES mlp.cpp network_fit.cpp DEPENDS qbeam::core_base)
# The plant model's parameters fitted to a record.
qbeam_core_concept(identification SOURCES identification.cpp DEPENDS qbeam::core_control)
# The whole experiment: its configuration, the network as a controller and its refinement,
# the trials and the table, robustness and sweeps.
qbeam_core_concept(experiment
  SOURCES experiment.cpp experiment_config.cpp network_controller.cpp network_refine.cpp
          robustness.cpp sweep.cpp
  DEPENDS qbeam::core_learning qbeam::core_network)

add_library(qbeam_core INTERFACE)
add_library(qbeam::core ALIAS qbeam_core)
target_link_libraries(qbeam_core INTERFACE qbeam::core_experiment qbeam::core_identification)
