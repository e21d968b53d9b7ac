include(GoogleTest)

# One test file per unit, same stem as the unit; one binary so the suite links once.
add_executable(qbeam_unit_tests
  unit/ball_beam_model_test.cpp
  unit/experiment_test.cpp
  unit/grid_test.cpp
  unit/json_codec_test.cpp
  unit/lqr_controller_test.cpp
  unit/mlp_test.cpp
  unit/network_fit_test.cpp
  unit/params_test.cpp
  unit/pid_controller_test.cpp
  unit/q_agent_test.cpp
  unit/random_test.cpp
  unit/sensor_model_test.cpp
  unit/step_metrics_test.cpp
  unit/trial_learner_test.cpp)
target_link_libraries(qbeam_unit_tests PRIVATE qbeam::core qbeam::api GTest::gtest GTest::gtest_main)
qbeam_set_warnings(qbeam_unit_tests)
gtest_discover_tests(qbeam_unit_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS unit)

# Counts every heap allocation: a binary of its own because it replaces operator new.
add_executable(qbeam_allocation_tests unit/allocation_test.cpp)
target_link_libraries(qbeam_allocation_tests PRIVATE qbeam::core GTest::gtest GTest::gtest_main)
target_include_directories(qbeam_allocation_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
qbeam_set_warnings(qbeam_allocation_tests)
gtest_discover_tests(qbeam_allocation_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS unit)

# The real-time hand-offs and histograms, with threads (run under TSan by the tsan preset).
find_package(Threads REQUIRED)
add_executable(qbeam_rt_tests rt/spsc_ring_test.cpp rt/seqlock_test.cpp rt/latency_histogram_test.cpp)
target_link_libraries(qbeam_rt_tests PRIVATE qbeam_daemon_lib GTest::gtest GTest::gtest_main
                                             Threads::Threads)
qbeam_set_warnings(qbeam_rt_tests)
gtest_discover_tests(qbeam_rt_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS rt)

# The daemon's loop on the simulated plant, in-process.
add_executable(qbeam_daemon_tests daemon/control_loop_test.cpp daemon/supervisor_test.cpp)
target_link_libraries(qbeam_daemon_tests PRIVATE qbeam_daemon_lib GTest::gtest GTest::gtest_main
                                                 Threads::Threads)
target_include_directories(qbeam_daemon_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
qbeam_set_warnings(qbeam_daemon_tests)
gtest_discover_tests(qbeam_daemon_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS daemon)

# The rig's serial and Firmata code against a fake Uno on a pseudo-terminal.
add_executable(qbeam_rig_tests rig/calibrate_test.cpp rig/calibration_test.cpp
                               rig/firmata_decoder_test.cpp rig/firmata_plant_test.cpp
                               rig/serial_port_test.cpp)
target_link_libraries(qbeam_rig_tests PRIVATE qbeam_daemon_lib GTest::gtest GTest::gtest_main
                                              Threads::Threads util)
target_include_directories(qbeam_rig_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
qbeam_set_warnings(qbeam_rig_tests)
gtest_discover_tests(qbeam_rig_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS rig)

add_executable(qbeam_loop_allocation_tests daemon/loop_allocation_test.cpp)
target_link_libraries(qbeam_loop_allocation_tests PRIVATE qbeam_daemon_lib GTest::gtest
                                                          GTest::gtest_main util)
target_include_directories(qbeam_loop_allocation_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
qbeam_set_warnings(qbeam_loop_allocation_tests)
gtest_discover_tests(qbeam_loop_allocation_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS daemon)

# The real qbeamd binary, driven as a user drives it.
add_executable(qbeam_cli_tests cli/cli_test.cpp cli/serve_test.cpp)
target_link_libraries(qbeam_cli_tests PRIVATE nlohmann_json::nlohmann_json GTest::gtest GTest::gtest_main)
target_compile_definitions(qbeam_cli_tests PRIVATE
  QBEAMD_PATH="$<TARGET_FILE:qbeamd>" QBEAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(qbeam_cli_tests qbeamd)
target_include_directories(qbeam_cli_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
qbeam_set_warnings(qbeam_cli_tests)
gtest_discover_tests(qbeam_cli_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS cli)

# The REST API: the OpenAPI document against the routes, and the real daemon over HTTP.
add_executable(qbeam_api_unit_tests api/openapi_test.cpp unit/request_guard_test.cpp)
target_link_libraries(qbeam_api_unit_tests PRIVATE qbeam::api GTest::gtest GTest::gtest_main)
qbeam_set_warnings(qbeam_api_unit_tests)
gtest_discover_tests(qbeam_api_unit_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS unit)

add_executable(qbeam_api_tests api/rest_api_test.cpp api/rig_api_test.cpp api/safety_test.cpp
                               api/persistence_test.cpp)
target_link_libraries(qbeam_api_tests PRIVATE qbeam::core PkgConfig::HTTPLIB nlohmann_json::nlohmann_json
                                              GTest::gtest GTest::gtest_main Threads::Threads util)
target_compile_definitions(qbeam_api_tests PRIVATE QBEAMD_PATH="$<TARGET_FILE:qbeamd>"
                                                   QBEAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(qbeam_api_tests qbeamd)
target_include_directories(qbeam_api_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
qbeam_set_warnings(qbeam_api_tests)
gtest_discover_tests(qbeam_api_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS api TIMEOUT 120)

# The service files as shipped (systemd-analyze, cmake --install, cpack).
# Every command line of README.md and docs/*.md, as written, against the real daemon.
find_package(Python3 COMPONENTS Interpreter)
if(Python3_FOUND)
  if(QBEAM_SANITIZE)
    set(QBEAM_DOC_TIME_LIMIT 5)  # the sanitized daemon answers 2-10 times slower
  else()
    set(QBEAM_DOC_TIME_LIMIT 1)
  endif()
  add_test(NAME docs.commands
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/docs/doc_commands_test.py
                   $<TARGET_FILE:qbeamd> ${PROJECT_SOURCE_DIR} --time-limit-s ${QBEAM_DOC_TIME_LIMIT})
  set_tests_properties(docs.commands PROPERTIES LABELS docs TIMEOUT 300)
endif()

find_program(SYSTEMD_ANALYZE systemd-analyze)
foreach(check verify security install package)
  if(check MATCHES "verify|security" AND NOT SYSTEMD_ANALYZE)
    continue()
  endif()
  add_test(NAME systemd.${check}
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/systemd/check_service.sh ${check} ${CMAKE_BINARY_DIR}
                   $<TARGET_FILE:qbeamd>)
  set_tests_properties(systemd.${check} PROPERTIES LABELS systemd TIMEOUT 120)
endforeach()

# The dashboard in headless Chromium (Debian's) through playwright-core, against the real daemon.
find_program(CHROMIUM chromium)
find_program(NODE node)
if(CHROMIUM AND NODE AND EXISTS ${PROJECT_SOURCE_DIR}/web/node_modules/playwright-core AND TARGET web)
  add_test(NAME browser.dashboard
           COMMAND ${NODE} --test ${PROJECT_SOURCE_DIR}/web/tests/
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/web)
  set_tests_properties(browser.dashboard PROPERTIES LABELS browser TIMEOUT 180
    ENVIRONMENT "QBEAMD=$<TARGET_FILE:qbeamd>;CHROMIUM=${CHROMIUM};QBEAM_TEST_OUTPUT=${CMAKE_BINARY_DIR}/test-output")
endif()

# Lint: the OpenAPI document passes Redocly's recommended rules (web/'s npm tools).
find_program(REDOCLY redocly PATHS ${PROJECT_SOURCE_DIR}/web/node_modules/.bin NO_DEFAULT_PATH)
if(REDOCLY)
  add_test(NAME lint.openapi COMMAND ${REDOCLY} lint --format=stylish
                                     ${PROJECT_SOURCE_DIR}/api/openapi.json)
  set_tests_properties(lint.openapi PROPERTIES LABELS lint)
endif()

# Lint: the checked-in .clang-format holds for every source file.
find_program(CLANG_FORMAT clang-format)
if(CLANG_FORMAT)
  add_test(NAME lint.clang_format
           COMMAND ${CMAKE_COMMAND} -DCLANG_FORMAT=${CLANG_FORMAT} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
                   -P ${PROJECT_SOURCE_DIR}/cmake/CheckFormat.cmake)
  set_tests_properties(lint.clang_format PROPERTIES LABELS lint)
endif()

# Lint: the checked-in .clang-tidy holds, as errors, for the project's sources.
find_program(RUN_CLANG_TIDY NAMES run-clang-tidy run-clang-tidy-14)
if(RUN_CLANG_TIDY)
  add_test(NAME lint.clang_tidy
           COMMAND ${RUN_CLANG_TIDY} -p ${CMAKE_BINARY_DIR} -quiet
                   "${PROJECT_SOURCE_DIR}/(core|api|daemon)/src/")
  set_tests_properties(lint.clang_tidy PROPERTIES LABELS lint TIMEOUT 900)
endif()

if(QBEAM_BUILD_BENCH)
  add_subdirectory(bench)
endif()

option(QBEAM_FUZZ "Build the libFuzzer targets in tests/fuzz (clang)" OFF)
if(QBEAM_FUZZ)
  add_subdirectory(fuzz)
endif()
