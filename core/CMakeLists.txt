# core/: pure computation, no I/O, no threads.
add_library(qbeam_core
  src/ball_beam_events.cpp
  src/ball_beam_model.cpp
  src/ball_observer.cpp
  src/controller.cpp
  src/experiment.cpp
  src/experiment_config.cpp
  src/grid.cpp
  src/identification.cpp
  src/learning_space.cpp
  src/linear_model.cpp
  src/lqr_controller.cpp
  src/mlp.cpp
  src/network_controller.cpp
  src/network_fit.cpp
  src/network_refine.cpp
  src/params.cpp
  src/pid_controller.cpp
  src/policy.cpp
  src/q_agent.cpp
  src/random.cpp
  src/robustness.cpp
  src/sensor_model.cpp
  src/simulated_rig.cpp
  src/step_metrics.cpp
  src/sweep.cpp
  src/trial_learner.cpp)
add_library(qbeam::core ALIAS qbeam_core)
target_include_directories(qbeam_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(qbeam_core PUBLIC Eigen3::Eigen)
qbeam_set_warnings(qbeam_core)
