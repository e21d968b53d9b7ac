include(GoogleTest)
# tests/ mirrors the tree: tests/core for core/, tests/api for api/ (and the real daemon over
# HTTP), tests/<folder> for each folder of daemon/src, tests/cli for the qbeamd binary.

# ThreadSanitizer checks what runs on more than one thread. core/ and the API's codec and guard
# have no threads: under TSan their tests would run ten times slower and check nothing, so the
# tsan preset does not build them (release and asan do).
if(NOT QBEAM_SANITIZE STREQUAL "thread")
  # One test file per unit with logic of its own, same stem as the unit (docs/ARCHITECTURE.md
  # names the units tested through their users); one binary so the suite links once.
  add_executable(qbeam_unit_tests
    core/ball_beam_events_test.cpp
    core/ball_beam_model_test.cpp
    core/experiment_test.cpp
    core/grid_test.cpp
    core/identification_test.cpp
    core/lqr_controller_test.cpp
    core/mlp_test.cpp
    core/network_fit_test.cpp
    core/network_refine_test.cpp
    core/params_test.cpp
    core/pid_controller_test.cpp
    core/robustness_test.cpp
    core/q_agent_test.cpp
    core/random_test.cpp
    core/sensor_model_test.cpp
    core/simulated_rig_test.cpp
    core/step_metrics_test.cpp
    core/trial_learner_test.cpp)
  target_link_libraries(qbeam_unit_tests PRIVATE qbeam::core qbeam::api GTest::gtest GTest::gtest_main)
  target_include_directories(qbeam_unit_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  qbeam_set_warnings(qbeam_unit_tests)
  gtest_discover_tests(qbeam_unit_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS unit)

  # Counts every heap allocation: a binary of its own because it replaces operator new.
  add_executable(qbeam_allocation_tests core/allocation_test.cpp)
  target_link_libraries(qbeam_allocation_tests PRIVATE qbeam::core GTest::gtest GTest::gtest_main)
  target_include_directories(qbeam_allocation_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  qbeam_set_warnings(qbeam_allocation_tests)
  gtest_discover_tests(qbeam_allocation_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS unit)
endif()

# The real-time hand-offs and histograms, with threads (run under TSan by the tsan preset); and
# the daemon's common pieces.
find_package(Threads REQUIRED)
add_executable(qbeam_rt_tests rt/spsc_ring_test.cpp rt/seqlock_test.cpp rt/latency_histogram_test.cpp
                              rt/thread_test.cpp rt/stall_watch_test.cpp common/trial_id_test.cpp
                              common/atomic_file_test.cpp)
target_link_libraries(qbeam_rt_tests PRIVATE qbeam_rt qbeam_common GTest::gtest GTest::gtest_main
                                             Threads::Threads)
target_include_directories(qbeam_rt_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
qbeam_set_warnings(qbeam_rt_tests)
gtest_discover_tests(qbeam_rt_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS rt)

# The loop and its handle on the simulated plant, in-process; the supervisor's parts; the API
# backend with the loop on its own thread.
add_executable(qbeam_daemon_tests loop/control_loop_test.cpp loop/loop_handle_test.cpp
                                  loop/agent_mode_test.cpp
                                  loop/placement_test.cpp
                                  supervisor/supervisor_test.cpp supervisor/session_log_test.cpp
                                  supervisor/telemetry_history_test.cpp
                                  supervisor/state_store_test.cpp supervisor/model_refiner_test.cpp
                                  supervisor/calibration_state_test.cpp
                                  config/serve_config_test.cpp api_backend/body_cache_test.cpp
                                  api_backend/requests_test.cpp api_backend/mode_names_test.cpp
                                  report/identification_files_test.cpp)
target_link_libraries(qbeam_daemon_tests PRIVATE qbeam_api_backend GTest::gtest GTest::gtest_main
                                                 Threads::Threads)
target_include_directories(qbeam_daemon_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
qbeam_set_warnings(qbeam_daemon_tests)
gtest_discover_tests(qbeam_daemon_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS daemon)

# The boards the rig's tests run on: the fake Uno, and an Uno emulated by simavr running the real
# StandardFirmata 2.4 (tests/uno/fetch-firmware puts it in tests/uno/firmware/; .ci/install-deps
# runs it).
find_library(SIMAVR_LIBRARY simavr)
find_path(SIMAVR_INCLUDE_DIR simavr/sim_avr.h)
set(QBEAM_UNO_FIRMWARE ${CMAKE_CURRENT_SOURCE_DIR}/uno/firmware/StandardFirmata-2.4-uno.hex)
set(QBEAM_UNO_FIRMWARE_SHA256 6d57ea7cf30e26c9c2f3a01ee37907d2c951f8bc9c27f84dddad12fa9c8b8f36)
if(NOT SIMAVR_LIBRARY OR NOT SIMAVR_INCLUDE_DIR)
  message(FATAL_ERROR "simavr is missing (Debian: libsimavr-dev); .ci/install-deps installs it")
endif()
if(NOT EXISTS ${QBEAM_UNO_FIRMWARE})
  message(FATAL_ERROR "${QBEAM_UNO_FIRMWARE} is missing; tests/uno/fetch-firmware (run by "
                      ".ci/install-deps) fetches it")
endif()
file(SHA256 ${QBEAM_UNO_FIRMWARE} uno_firmware_sha256)
if(NOT uno_firmware_sha256 STREQUAL QBEAM_UNO_FIRMWARE_SHA256)
  message(FATAL_ERROR "${QBEAM_UNO_FIRMWARE} is not the build expected (sha256 "
                      "${uno_firmware_sha256}); run tests/uno/fetch-firmware again")
endif()
add_library(qbeam_test_boards STATIC uno/emulated_uno.cpp uno/boards.cpp)
target_link_libraries(qbeam_test_boards PUBLIC qbeam::core ${SIMAVR_LIBRARY} Threads::Threads util)
target_include_directories(qbeam_test_boards PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(qbeam_test_boards SYSTEM PRIVATE ${SIMAVR_INCLUDE_DIR})
qbeam_set_warnings(qbeam_test_boards)
# For people without a rig: the emulated Uno on its own, for qbeamd serve --plant firmata. Not in
# the sanitized builds, which run none of the emulated Uno's tests (CMakePresets.json).
if(NOT QBEAM_SANITIZE)
  add_executable(qbeam-uno uno/main.cpp)
  target_link_libraries(qbeam-uno PRIVATE qbeam_test_boards CLI11::CLI11)
  qbeam_set_warnings(qbeam-uno)
endif()

# The rig's serial and Firmata code against a fake Uno on a pseudo-terminal, and calibrate.
add_executable(qbeam_rig_tests commands/calibrate_test.cpp plant/firmata/calibration_test.cpp
                               plant/firmata/firmata_decoder_test.cpp
                               plant/firmata/firmata_plant_test.cpp
                               plant/firmata/serial_port_test.cpp)
target_link_libraries(qbeam_rig_tests PRIVATE qbeam_commands qbeam_firmata qbeam_test_boards GTest::gtest
                                              GTest::gtest_main Threads::Threads util)
target_include_directories(qbeam_rig_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
qbeam_set_warnings(qbeam_rig_tests)
gtest_discover_tests(qbeam_rig_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS rig)

# The loop's allocation counter replaces operator new. clang's ThreadSanitizer links its own
# operator new statically (libclang_rt.tsan_cxx), so the two clash at link time: the tsan build
# leaves this binary out (release and asan run it; the loop's threads are TSan's in the daemon
# and rig tests).
if(NOT QBEAM_SANITIZE STREQUAL "thread")
  add_executable(qbeam_loop_allocation_tests loop/loop_allocation_test.cpp)
  target_link_libraries(qbeam_loop_allocation_tests PRIVATE qbeam_loop qbeam_firmata GTest::gtest
                                                            GTest::gtest_main util)
  target_include_directories(qbeam_loop_allocation_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  qbeam_set_warnings(qbeam_loop_allocation_tests)
  gtest_discover_tests(qbeam_loop_allocation_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS daemon)
endif()

# The real qbeamd binary, driven as a user drives it.
add_executable(qbeam_cli_tests cli/cli_test.cpp cli/serve_test.cpp)
target_link_libraries(qbeam_cli_tests PRIVATE nlohmann_json::nlohmann_json GTest::gtest GTest::gtest_main)
# No absolute path is compiled in (tests/support/build_paths.hpp finds qbeamd and the sources).
target_compile_definitions(qbeam_cli_tests PRIVATE QBEAM_VERSION="${PROJECT_VERSION}")
add_dependencies(qbeam_cli_tests qbeamd)
target_include_directories(qbeam_cli_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
qbeam_set_warnings(qbeam_cli_tests)
gtest_discover_tests(qbeam_cli_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS cli)

# The REST API: the OpenAPI document against the routes, and the real daemon over HTTP.
if(NOT QBEAM_SANITIZE STREQUAL "thread")  # single-threaded, as the unit tests above
  add_executable(qbeam_api_unit_tests api/openapi_test.cpp api/request_guard_test.cpp
                                      api/json_codec_test.cpp)
  target_link_libraries(qbeam_api_unit_tests PRIVATE qbeam::api GTest::gtest GTest::gtest_main)
  qbeam_set_warnings(qbeam_api_unit_tests)
  gtest_discover_tests(qbeam_api_unit_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS unit)
endif()

add_executable(qbeam_api_tests api/rest_api_test.cpp api/rig_api_test.cpp api/safety_test.cpp
                               api/persistence_test.cpp api/reload_test.cpp api/deploy_test.cpp
                               api/identify_rig_test.cpp api/identification_api_test.cpp
                               api/commission_test.cpp api/agent_rig_test.cpp)
target_link_libraries(qbeam_api_tests PRIVATE qbeam::core qbeam_test_boards PkgConfig::HTTPLIB nlohmann_json::nlohmann_json
                                              GTest::gtest GTest::gtest_main Threads::Threads util)
target_compile_definitions(qbeam_api_tests PRIVATE QBEAM_VERSION="${PROJECT_VERSION}")
add_dependencies(qbeam_api_tests qbeamd)
target_include_directories(qbeam_api_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
qbeam_set_warnings(qbeam_api_tests)
gtest_discover_tests(qbeam_api_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS api TIMEOUT 120)

# The tests that take minutes under a sanitizer get the label `long` (tests/long_tests.cmake).
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_SOURCE_DIR}/long_tests.cmake)
# The tests that judge wall-clock time (tests/timing_tests.cmake, docs/DEVELOPING.md): timing.reset
# clears their records before the first, timing.retry runs the inconclusive ones again, alone,
# after the rest of the suite, and prints what each saw of the machine. Both are added by the
# include file, which runs after the tests are discovered (it needs their names); this file tells
# it where python and the build are.
find_package(Python3 COMPONENTS Interpreter REQUIRED)
file(GENERATE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/timing_paths.cmake
     CONTENT "set(QBEAM_PYTHON [==[${Python3_EXECUTABLE}]==])\nset(QBEAM_CMAKE [==[${CMAKE_COMMAND}]==])\nset(QBEAM_BUILD_DIR [==[${CMAKE_BINARY_DIR}]==])\n")
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_BINARY_DIR}/timing_paths.cmake
                                                          ${CMAKE_CURRENT_SOURCE_DIR}/timing_tests.cmake)
# The emulated Uno's tests run alone (tests/emulated_uno_tests.cmake).
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES
             ${CMAKE_CURRENT_SOURCE_DIR}/emulated_uno_tests.cmake)

# The test sources themselves build at -O0, in every build: gtest's macros and nlohmann-json's
# templates make them the longest to compile (json_codec_test.cpp: 33 s at release's -O3, 20 s at
# -O0; 81 s and 28 s at -O1 and -O0 under ASan), while the time they run is spent in the
# libraries and the daemon under test, which keep the preset's optimisation. Not the rt tests:
# the rings and the seqlock are templates their tests instantiate, and at -O0 under TSan a reader
# of the large table completed 17 copies in 20 s where the test asks for 300. Fortify needs an
# optimised build, and the tests are not shipped: it is off in them.
foreach(target qbeam_unit_tests qbeam_allocation_tests qbeam_daemon_tests qbeam_rig_tests
               qbeam_loop_allocation_tests qbeam_cli_tests qbeam_api_unit_tests qbeam_api_tests)
  if(TARGET ${target})
    target_compile_options(${target} PRIVATE -O0 -U_FORTIFY_SOURCE)
  endif()
endforeach()

# The service files as shipped (systemd-analyze, cmake --install, cpack).
# Every command line of README.md and docs/*.md, as written, against the real daemon.
find_package(Python3 COMPONENTS Interpreter)
if(Python3_FOUND)
  if(QBEAM_SANITIZE)
    set(QBEAM_DOC_TIME_LIMIT 5)  # the sanitized daemon answers 2-10 times slower
    set(QBEAM_DOC_TIMEOUT 1800)  # a hang guard; the sweep transcript alone may take 180 s x 5
  else()
    set(QBEAM_DOC_TIME_LIMIT 1)
    set(QBEAM_DOC_TIMEOUT 600)  # a hang guard: a loaded day runs the 21-220 sweep for 60 s+
  endif()
  add_test(NAME docs.commands
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/docs/doc_commands_test.py
                   $<TARGET_FILE:qbeamd> ${PROJECT_SOURCE_DIR} --time-limit-s ${QBEAM_DOC_TIME_LIMIT})
  set_tests_properties(docs.commands PROPERTIES LABELS docs TIMEOUT ${QBEAM_DOC_TIMEOUT} COST 100)
  # docs/HARDWARE.md's emulated-Uno walkthrough, as written.
  add_test(NAME uno.walkthrough
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/uno/walkthrough_test.py
                   ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
  set_tests_properties(uno.walkthrough PROPERTIES LABELS "docs;rig;uno" TIMEOUT 180 PROCESSORS 2)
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
# The package check runs cpack and lintian, seconds of both cores: alone, so that the rig tests'
# fake boards (threads that report every 10 ms) are not starved beside it.
if(TARGET qbeamd)
  set_tests_properties(systemd.package PROPERTIES RUN_SERIAL TRUE)
endif()

# The udev rule under udev itself, each board emulated by umockdev (root: a mount namespace).
find_program(UMOCKDEV_RUN umockdev-run)
find_program(UDEVADM udevadm PATHS /usr/bin /bin /sbin)
if(UMOCKDEV_RUN AND UDEVADM)
  add_test(NAME systemd.udev
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/systemd/udev_rule_test.sh
                   ${PROJECT_SOURCE_DIR}/systemd/99-qbeam-arduino.rules)
  set_tests_properties(systemd.udev PROPERTIES LABELS systemd TIMEOUT 60 SKIP_RETURN_CODE 77)
endif()

# Fleet monitoring (examples/monitoring/): promtool checks and tests the alert rules, and every
# metric the rules and the Grafana dashboard query is one the real daemon exports.
find_program(PROMTOOL promtool)
if(PROMTOOL AND Python3_EXECUTABLE)
  add_test(NAME systemd.monitoring
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/systemd/monitoring_test.py
                   $<TARGET_FILE:qbeamd> ${PROMTOOL} ${PROJECT_SOURCE_DIR})
  set_tests_properties(systemd.monitoring PROPERTIES LABELS systemd TIMEOUT 120)
endif()

# The API against its OpenAPI document through Prism, a validating proxy from npm (web/'s tools).
find_program(NODE node)
if(NODE AND EXISTS ${PROJECT_SOURCE_DIR}/web/node_modules/.bin/prism)
  add_test(NAME api.contract
           COMMAND ${NODE} --test ${CMAKE_CURRENT_SOURCE_DIR}/api/contract.test.mjs)
  set_tests_properties(api.contract PROPERTIES LABELS api TIMEOUT 300
    ENVIRONMENT "QBEAMD=$<TARGET_FILE:qbeamd>")
endif()

# The dashboard in headless Chromium (Debian's) through playwright-core, against the real daemon.
find_program(CHROMIUM chromium)
find_program(NODE node)
if(CHROMIUM AND NODE AND EXISTS ${PROJECT_SOURCE_DIR}/web/node_modules/playwright-core AND TARGET web)
  add_test(NAME browser.dashboard
           COMMAND ${NODE} --test ${PROJECT_SOURCE_DIR}/web/tests/
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/web)
  set_tests_properties(browser.dashboard PROPERTIES LABELS browser TIMEOUT 300 COST 100
    ENVIRONMENT "QBEAMD=$<TARGET_FILE:qbeamd>;CHROMIUM=${CHROMIUM};QBEAM_TEST_OUTPUT=${CMAKE_BINARY_DIR}/test-output;QBEAM_WEB_DIR=${QBEAM_WEB_DIST}")
  # The commissioning panel's test drives the emulated Uno, where it is built.
  if(TARGET qbeam-uno)
    set_property(TEST browser.dashboard APPEND PROPERTY ENVIRONMENT
      "QBEAM_UNO=$<TARGET_FILE:qbeam-uno>;QBEAM_UNO_FIRMWARE=${QBEAM_UNO_FIRMWARE}")
  endif()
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

# Lint: the checked-in .clang-tidy holds, as errors, for the project's sources. Two tests: the
# AST checks (lint.clang_tidy, every run) and clang's path-sensitive static analyser
# (lint.clang_analyzer, label `analyze`, which the release test preset leaves out and the
# `analyze` test preset runs). The analyser is about 40 % of the whole on two cores (81 s of one
# core for rest_server.cpp with it, 50 s without, on a VM running 2.4x slow), which CI's time
# could not afford on top of three builds and their suites.
# Both go through tests/lint/clang_tidy_cached.py: a file whose compile sees the same text as at
# an earlier clean analysis (its preprocessed source, arguments, .clang-tidy, clang-tidy's
# version) is not analysed again; the cache is outside the tree, so a fresh clone hits too.
find_program(CLANG_TIDY NAMES clang-tidy clang-tidy-14)
if(CLANG_TIDY AND Python3_EXECUTABLE)
  set(qbeam_tidy_sources "^${PROJECT_SOURCE_DIR}/(core/[a-z_]+|api|daemon)/src/")
  set(qbeam_tidy ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/lint/clang_tidy_cached.py
                 --clang-tidy=${CLANG_TIDY} ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR}
                 ${qbeam_tidy_sources})
  add_test(NAME lint.clang_tidy COMMAND nice -n 19 ${qbeam_tidy} --checks=-clang-analyzer-*)
  add_test(NAME lint.clang_analyzer
           COMMAND nice -n 19 ${qbeam_tidy}
                   --checks=-*,clang-analyzer-*,-clang-analyzer-optin.performance.Padding)
  # Hang guards: together 435-600 s on a quiet day, past 1600 s on a day this VM ran slow.
  # run-clang-tidy keeps both cores busy, at nice 19: the test beside it (its daemons and clients
  # nice 0, its loops SCHED_FIFO) takes the CPU first and clang-tidy the rest, so that it fills
  # the time the suite spends waiting instead of running alone (1 120 s of a 4 162 s CI run did).
  # The emulated Uno's tests still run alone (PROCESSORS 2), after it: COST starts
  # lint.clang_tidy first rather than last.
  set_tests_properties(lint.clang_tidy PROPERTIES LABELS lint TIMEOUT 2400 COST 1000)
  set_tests_properties(lint.clang_analyzer PROPERTIES LABELS "lint;analyze" TIMEOUT 2400
                                                      PROCESSORS 2)
endif()

# Lint: no include crosses a layer upward (core's concepts, api, daemon's folders), and the check
# fails on one that does.
if(Python3_EXECUTABLE)
  add_test(NAME lint.layers COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/lint/layers.py
                                    ${PROJECT_SOURCE_DIR})
  add_test(NAME lint.layers_self_test
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/lint/layers.py --self-test)
  set_tests_properties(lint.layers lint.layers_self_test PROPERTIES LABELS lint)
endif()

# The thread contracts bite: in the clang builds (-Wthread-safety as an error), each case of
# tests/thread_safety/ but the control case must fail to compile with clang's own words for it.
# The cases are targets outside `all`, built by the test; one build at a time in the tree.
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  set(qbeam_thread_safety_cases
      right_thread ""
      wrong_thread_step "calling function 'step' requires holding role 'loop_thread'"
      wrong_thread_plant "calling function 'read' requires holding role 'loop_thread'"
      unguarded_member "writing variable 'count' requires holding mutex 'counter.mutex' exclusively")
  while(qbeam_thread_safety_cases)
    list(POP_FRONT qbeam_thread_safety_cases case expected)
    add_library(thread_safety_${case} OBJECT EXCLUDE_FROM_ALL thread_safety/${case}.cpp)
    target_link_libraries(thread_safety_${case} PRIVATE qbeam_loop)
    qbeam_set_warnings(thread_safety_${case})
    add_test(NAME thread_safety.${case}
             COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target thread_safety_${case})
    set_tests_properties(thread_safety.${case} PROPERTIES LABELS contracts RESOURCE_LOCK build_tree)
    if(expected)
      set_tests_properties(thread_safety.${case} PROPERTIES PASS_REGULAR_EXPRESSION "${expected}")
    endif()
  endwhile()
endif()

# Lint: every entry of tests/timing_tests.cmake names a test of this build that needs `timing`.
add_test(NAME lint.timing_tests
         COMMAND ${CMAKE_COMMAND} -DBINARY_DIR=${CMAKE_BINARY_DIR}
                 -DLIST=${CMAKE_CURRENT_SOURCE_DIR}/timing_tests.cmake -DKIND=timing
                 -P ${PROJECT_SOURCE_DIR}/cmake/CheckTestList.cmake)
set_tests_properties(lint.timing_tests PROPERTIES LABELS lint)

# Lint: every entry of tests/long_tests.cmake names a test of this build.
add_test(NAME lint.long_tests
         COMMAND ${CMAKE_COMMAND} -DBINARY_DIR=${CMAKE_BINARY_DIR}
                 -DLIST=${CMAKE_CURRENT_SOURCE_DIR}/long_tests.cmake -DKIND=long
                 -P ${PROJECT_SOURCE_DIR}/cmake/CheckTestList.cmake)
set_tests_properties(lint.long_tests PROPERTIES LABELS lint)

if(QBEAM_BUILD_BENCH)
  add_subdirectory(bench)
endif()

if(QBEAM_FUZZ)
  add_subdirectory(fuzz)
endif()

# python/qbeam and the example agent against the real daemon (docs/AGENTS.md), on Debian's
# Python with python3-numpy (.ci/install-deps installs both).
find_program(QBEAM_SYSTEM_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT QBEAM_SYSTEM_PYTHON)
  message(FATAL_ERROR "/usr/bin/python3 is missing; .ci/install-deps installs it")
endif()
execute_process(COMMAND ${QBEAM_SYSTEM_PYTHON} -c "import numpy" RESULT_VARIABLE numpy_missing
                OUTPUT_QUIET ERROR_QUIET)
if(numpy_missing)
  message(FATAL_ERROR "numpy is missing from ${QBEAM_SYSTEM_PYTHON} (Debian: python3-numpy); "
                      ".ci/install-deps installs it")
endif()
foreach(case same_q holds realtime refusals pip)
  add_test(NAME agent.${case}
           COMMAND ${QBEAM_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/agent/agent_test.py
                   $<TARGET_FILE:qbeamd> ${PROJECT_SOURCE_DIR} ${case})
  set_tests_properties(agent.${case} PROPERTIES LABELS agent TIMEOUT 300)
endforeach()
# The example's table, learned in lock-step, tried on the emulated Uno on the real clock: labelled
# uno (alone on the machine, as the other emulated-Uno tests; not in the sanitized builds, which
# have no qbeam-uno) and started first.
if(NOT QBEAM_SANITIZE)
  add_test(NAME agent.uno
           COMMAND ${QBEAM_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/agent/agent_test.py
                   $<TARGET_FILE:qbeamd> ${PROJECT_SOURCE_DIR} uno $<TARGET_FILE:qbeam-uno>)
  set_tests_properties(agent.uno PROPERTIES LABELS "agent;uno" TIMEOUT 900 PROCESSORS 2 COST 100)
endif()
# agent.realtime runs itself once more when the machine stalled the agent past its deadline (its
# own longest gap between actions says so), and says so.
