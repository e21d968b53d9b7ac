# Benchmarks: built with the tree, run by hand or by tests/bench/run, never in the test suite.
find_package(benchmark REQUIRED)
add_executable(qbeam_core_bench core_bench.cpp)
target_link_libraries(qbeam_core_bench PRIVATE qbeam::core benchmark::benchmark)
qbeam_set_warnings(qbeam_core_bench)

# The model-based baselines on rigs their design was not chosen on (docs/MODEL.md).
add_executable(baselines_held_out baselines_held_out.cpp)
target_link_libraries(baselines_held_out PRIVATE qbeam::core)
qbeam_set_warnings(baselines_held_out)

add_executable(loop_latency loop_latency.cpp)
target_link_libraries(loop_latency PRIVATE qbeam_loop)
qbeam_set_warnings(loop_latency)

add_executable(api_throughput api_throughput.cpp)
target_link_libraries(api_throughput PRIVATE PkgConfig::HTTPLIB Threads::Threads)
qbeam_set_warnings(api_throughput)

# The e-stop path of the real daemon on the fake Uno (tests/support): request → level servo command.
add_executable(estop_latency estop_latency.cpp)
target_link_libraries(estop_latency PRIVATE qbeam::core GTest::gtest Threads::Threads util)
target_include_directories(estop_latency PRIVATE ${PROJECT_SOURCE_DIR}/tests)
add_dependencies(estop_latency qbeamd)
qbeam_set_warnings(estop_latency)

# The plant model's fixed-step RK4 against its converged solution, per friction regime.
add_executable(integrator_accuracy integrator_accuracy.cpp)
target_link_libraries(integrator_accuracy PRIVATE qbeam::core)
qbeam_set_warnings(integrator_accuracy)

# The LQR an unidentified rig gets, on rigs spread over what a bench rig may be (docs/MODEL.md).
add_executable(unidentified_baselines unidentified_baselines.cpp)
target_link_libraries(unidentified_baselines PRIVATE qbeam::core)
qbeam_set_warnings(unidentified_baselines)
