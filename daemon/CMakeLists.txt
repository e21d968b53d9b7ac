# daemon/: the qbeamd executable (CLI, and the I/O the core never does).
add_library(qbeam_daemon_lib STATIC
  src/calibrate.cpp src/cli.cpp src/control_loop.cpp src/experiment_report.cpp src/serve.cpp
  src/supervisor.cpp src/supervisor_api.cpp
  src/rig/calibration.cpp src/rig/firmata.cpp src/rig/firmata_plant.cpp src/rig/serial_port.cpp)
target_compile_definitions(qbeam_daemon_lib PRIVATE
  QBEAM_VERSION="${PROJECT_VERSION}"
  QBEAM_INSTALLED_WEB_DIR="${CMAKE_INSTALL_FULL_DATADIR}/qbeam/web"
  QBEAM_SOURCE_WEB_DIR="${PROJECT_SOURCE_DIR}/web/dist")
target_include_directories(qbeam_daemon_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
find_package(Threads REQUIRED)
target_link_libraries(qbeam_daemon_lib PUBLIC qbeam::core qbeam::api PkgConfig::SYSTEMD
                      PkgConfig::SERIALPORT Threads::Threads)
qbeam_set_warnings(qbeam_daemon_lib)

add_executable(qbeamd src/main.cpp)
target_link_libraries(qbeamd PRIVATE qbeam_daemon_lib CLI11::CLI11)
qbeam_set_warnings(qbeamd)
install(TARGETS qbeamd RUNTIME DESTINATION bin)
