# daemon/: the qbeamd executable, one library per folder of src/, so that each layer's
# dependencies show below. Real-time code is in rt/, loop/ and the plants' read/write; everything
# else runs on other threads. core/ and commands/ never depend on the loop.
find_package(Threads REQUIRED)
set(QBEAM_DAEMON_SRC ${CMAKE_CURRENT_SOURCE_DIR}/src)

# Each library exposes only its own folder's headers: its include directory holds links to
# them and nothing else (src/<folder>/*.hpp, found at configure time), so that a folder can
# include a header only of a library it links. tests/lint/layers.py says which links may exist.
function(qbeam_daemon_headers name folder)
  set(dir ${CMAKE_CURRENT_BINARY_DIR}/include/${name})
  file(REMOVE_RECURSE ${dir})
  file(MAKE_DIRECTORY ${dir}/${folder})
  file(GLOB headers CONFIGURE_DEPENDS ${QBEAM_DAEMON_SRC}/${folder}/*.hpp)
  foreach(header IN LISTS headers)
    get_filename_component(file ${header} NAME)
    file(CREATE_LINK ${header} ${dir}/${folder}/${file} SYMBOLIC)
  endforeach()
  set(${name}_include ${dir} PARENT_SCOPE)
endfunction()

function(qbeam_daemon_library name)
  cmake_parse_arguments(LIB "" "FOLDER" "SOURCES;DEPENDS" ${ARGN})
  add_library(${name} STATIC ${LIB_SOURCES})
  qbeam_daemon_headers(${name} ${LIB_FOLDER})
  target_include_directories(${name} PUBLIC ${${name}_include})
  target_link_libraries(${name} PUBLIC ${LIB_DEPENDS})
  qbeam_set_warnings(${name})
endfunction()

# Real-time building blocks: rings with one end per thread, seqlocks, histograms, the FIFO thread.
qbeam_daemon_library(qbeam_rt FOLDER rt SOURCES src/rt/thread.cpp
  DEPENDS qbeam::core_base Threads::Threads)
# Clock, units' text, log lines, atomic files, blocked signals, child processes, trial ids,
# errors, the mode names.
qbeam_daemon_library(qbeam_common FOLDER common
  SOURCES src/common/atomic_file.cpp src/common/blocked_signals.cpp src/common/child_process.cpp
          src/common/clock.cpp
          src/common/log.cpp
          src/common/trial_id.cpp
  DEPENDS qbeam::core)
# The Plant interface and the simulated plant (headers only).
add_library(qbeam_plant INTERFACE)
qbeam_daemon_headers(qbeam_plant plant)
target_include_directories(qbeam_plant INTERFACE ${qbeam_plant_include})
target_link_libraries(qbeam_plant INTERFACE qbeam_rt qbeam_common qbeam::core
                      nlohmann_json::nlohmann_json)
# The Arduino rig: Firmata codec, serial port, handshake, calibration, the plant and its link.
qbeam_daemon_library(qbeam_firmata FOLDER plant/firmata
  SOURCES src/plant/firmata/calibration.cpp src/plant/firmata/firmata.cpp
          src/plant/firmata/firmata_link.cpp src/plant/firmata/firmata_plant.cpp
          src/plant/firmata/handshake.cpp src/plant/firmata/rig_params.cpp
          src/plant/firmata/serial_port.cpp
  DEPENDS qbeam_plant qbeam_rt qbeam_common PkgConfig::SERIALPORT Threads::Threads)
# The control loop (its thread alone) and its handle (every other thread's side of it).
qbeam_daemon_library(qbeam_loop FOLDER loop
  SOURCES src/loop/control_loop.cpp src/loop/control_loop_agent.cpp src/loop/loop_handle.cpp
          src/loop/placement.cpp
  DEPENDS qbeam_plant qbeam_rt qbeam_common qbeam::core)
# What serve runs with: the serve.* keys and the configuration's sources.
qbeam_daemon_library(qbeam_config FOLDER config SOURCES src/config/serve_config.cpp
  DEPENDS qbeam_firmata qbeam_common qbeam::api qbeam::core)
# Files for people, written by the commands and the supervisor alike: the paper's figures as SVG
# and an identification's documents (identification.json, profile.json, its CSV and figure).
qbeam_daemon_library(qbeam_report FOLDER report
  SOURCES src/report/figures.cpp src/report/identification_files.cpp
  DEPENDS qbeam_common qbeam::core nlohmann_json::nlohmann_json)
# Off the loop: state directory, session log, telemetry history, model refiner, sessions,
# identifications, sd_notify, housekeeping.
qbeam_daemon_library(qbeam_supervisor FOLDER supervisor
  SOURCES src/supervisor/housekeeping.cpp src/supervisor/learning_sessions.cpp
          src/supervisor/model_refiner.cpp src/supervisor/sd_notifier.cpp
          src/supervisor/commissioning.cpp src/supervisor/gate.cpp
          src/supervisor/identifications.cpp src/supervisor/calibration_state.cpp
          src/supervisor/session_log.cpp src/supervisor/state_store.cpp
          src/supervisor/supervisor.cpp src/supervisor/telemetry_history.cpp
  DEPENDS qbeam_loop qbeam_config qbeam_firmata qbeam_report qbeam_common qbeam::api
          PkgConfig::SYSTEMD)
# The REST API's routes, status and metrics on the supervisor.
qbeam_daemon_library(qbeam_api_backend FOLDER api_backend
  SOURCES src/api_backend/backend.cpp src/api_backend/metrics.cpp src/api_backend/requests.cpp
          src/api_backend/status.cpp
  DEPENDS qbeam_supervisor qbeam::api)
target_compile_definitions(qbeam_api_backend PRIVATE QBEAM_VERSION="${PROJECT_VERSION}")
# The offline subcommands: experiment, simulate, params, ports, calibrate, identify; and deploy,
# a client of a running daemon's API.
qbeam_daemon_library(qbeam_commands FOLDER commands
  SOURCES src/commands/calibrate.cpp src/commands/experiment.cpp
          src/commands/experiment_report.cpp src/commands/params.cpp src/commands/ports.cpp
          src/commands/sweep.cpp src/commands/identify.cpp src/commands/rig_excitation.cpp
          src/commands/deploy.cpp src/commands/api_client.cpp src/commands/commission.cpp
  DEPENDS qbeam_config qbeam_firmata qbeam_report qbeam_common qbeam::api qbeam::core
          PkgConfig::HTTPLIB)
# `qbeamd serve`: the wiring, the plant factory, PM QoS, shutdown.
qbeam_daemon_library(qbeam_serve FOLDER serve
  SOURCES src/serve/commission_handover.cpp src/serve/plant_factory.cpp src/serve/pm_qos.cpp
          src/serve/serve.cpp src/serve/agent_server.cpp
          src/serve/shutdown.cpp
  DEPENDS qbeam_api_backend qbeam_supervisor qbeam_loop qbeam_config qbeam_rt qbeam::api)
target_compile_definitions(qbeam_serve PRIVATE
  QBEAM_VERSION="${PROJECT_VERSION}"
  QBEAM_INSTALLED_WEB_DIR="${CMAKE_INSTALL_FULL_DATADIR}/qbeam/web")

add_executable(qbeamd src/main.cpp src/cli_reference.cpp)
target_include_directories(qbeamd PRIVATE ${QBEAM_DAEMON_SRC})
target_link_libraries(qbeamd PRIVATE qbeam_serve qbeam_commands CLI11::CLI11)
target_compile_definitions(qbeamd PRIVATE QBEAM_VERSION="${PROJECT_VERSION}")
qbeam_set_warnings(qbeamd)
install(TARGETS qbeamd RUNTIME DESTINATION bin)

# qbeamd(1) and the bash completion, printed by the built qbeamd from its own command line.
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/qbeamd.1.gz ${CMAKE_CURRENT_BINARY_DIR}/qbeamd.bash
  COMMAND $<TARGET_FILE:qbeamd> manual > qbeamd.1
  COMMAND gzip -9nf qbeamd.1
  COMMAND $<TARGET_FILE:qbeamd> completion bash > qbeamd.bash
  DEPENDS qbeamd
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
  COMMENT "qbeamd(1) and the bash completion, from qbeamd itself")
add_custom_target(qbeamd_reference ALL DEPENDS ${CMAKE_CURRENT_BINARY_DIR}/qbeamd.1.gz
                                               ${CMAKE_CURRENT_BINARY_DIR}/qbeamd.bash)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/qbeamd.1.gz DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/qbeamd.bash
        DESTINATION ${CMAKE_INSTALL_DATADIR}/bash-completion/completions RENAME qbeamd)
