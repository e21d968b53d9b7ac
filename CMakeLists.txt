cmake_minimum_required(VERSION 3.25)
project(qbeam VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Hard-real-time ball-and-beam Q-learning control daemon")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(QBEAM_BUILD_TESTS "Build the test suite" ON)
option(QBEAM_BUILD_BENCH "Build the benchmarks in tests/bench" ON)
set(QBEAM_SANITIZE "" CACHE STRING "Sanitizers: empty, 'address,undefined' or 'thread'")

# ccache, when installed (.ci/install-deps installs it): its cache lives outside the tree
# (~/.cache/ccache), and CCACHE_BASEDIR makes the compile commands of a clone in another folder
# the same as this one's, so a fresh clone of the same sources hits. hash_dir off: the sanitized
# builds' -g1 would otherwise key every object on the build directory's absolute path. No compile
# holds an absolute path of its own (the tests find the build tree at run time,
# tests/support/build_paths.hpp), so every object can hit.
option(QBEAM_CCACHE "Compile through ccache when it is installed" ON)
find_program(QBEAM_CCACHE_PROGRAM ccache)
if(QBEAM_CCACHE AND QBEAM_CCACHE_PROGRAM AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER
      ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${PROJECT_SOURCE_DIR} CCACHE_NOHASHDIR=1
      CCACHE_MAXSIZE=8G ${QBEAM_CCACHE_PROGRAM})
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(QbeamWarnings)
include(GNUInstallDirs)

# Every third-party dependency comes from Debian's packages; nothing is fetched.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
pkg_check_modules(SERIALPORT REQUIRED IMPORTED_TARGET libserialport)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)

if(QBEAM_SANITIZE)
  # Line tables (-g1) are all a sanitizer's report needs; with -O1 (set by the asan and tsan
  # presets) a sanitized build compiles about twice as fast as at -O2 -g.
  add_compile_options(-fsanitize=${QBEAM_SANITIZE} -fno-omit-frame-pointer -g1)
  add_link_options(-fsanitize=${QBEAM_SANITIZE})
  # GCC says __SANITIZE_THREAD__, clang __has_feature(thread_sanitizer): the code asks these.
  if(QBEAM_SANITIZE MATCHES "thread")
    add_compile_definitions(QBEAM_TSAN=1)
  endif()
  if(QBEAM_SANITIZE MATCHES "address")
    add_compile_definitions(QBEAM_ASAN=1)
  endif()
endif()

option(QBEAM_FUZZ "Build the libFuzzer targets in tests/fuzz (clang, with QBEAM_SANITIZE)" OFF)
if(QBEAM_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "QBEAM_FUZZ needs clang (libFuzzer): CMAKE_CXX_COMPILER is ${CMAKE_CXX_COMPILER}")
  endif()
  # libFuzzer's coverage in every library, so that a fuzzer sees the branches of the parsers it
  # feeds (they live in the libraries, not in the targets); only the targets link libFuzzer.
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

if(NOT QBEAM_SANITIZE)
  # Debian's hardening (dpkg-buildflags): stack protector and clash protection, fortified libc
  # calls (optimised builds only: glibc needs -O), full RELRO with immediate binding, PIE.
  add_compile_options(-fstack-protector-strong -fstack-clash-protection -fcf-protection
                      $<$<NOT:$<CONFIG:Debug>>:-D_FORTIFY_SOURCE=2>)
  add_link_options(-Wl,-z,relro,-z,now)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
  include(CheckPIESupported)
  check_pie_supported()
endif()

add_subdirectory(core)
add_subdirectory(api)
add_subdirectory(web)
add_subdirectory(daemon)
add_subdirectory(systemd)

if(QBEAM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()

# A Debian package of the daemon and its service files: cpack -G DEB in the build directory.
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME qbeam)
set(CPACK_PACKAGE_VENDOR "qbeam")
set(CPACK_PACKAGE_CONTACT "qbeam maintainers <maintainers@qbeam.dev>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "${PROJECT_DESCRIPTION}")
# The extended description (CPack puts the summary first and indents these lines).
set(CPACK_DEBIAN_PACKAGE_DESCRIPTION "qbeamd learns to balance a ball on a beam by tabular Q-learning, extracts the
greedy policy and fits a small neural network to it for continuous control.
A SCHED_FIFO thread reads the ball's position, learns and controls at a fixed
period, on an in-process simulated plant or on an Arduino Uno running
StandardFirmata; a REST API, a browser dashboard and Prometheus metrics let
people and scripts start trials, fetch the Q matrix and move networks.

The package holds the daemon, its systemd service (not enabled), the udev rule
for the Arduino, the dashboard, the manual page, bash completion and the
documentation.")
set(CPACK_STRIP_FILES ON)
set(CPACK_PACKAGING_INSTALL_PREFIX ${CMAKE_INSTALL_PREFIX})
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION misc)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "systemd (>= 247), udev, init-system-helpers (>= 1.54)")
# Debian's changelog and copyright, in /usr/share/doc/qbeam as policy wants them.
configure_file(packaging/changelog.in ${CMAKE_BINARY_DIR}/packaging/changelog @ONLY)
add_custom_command(OUTPUT ${CMAKE_BINARY_DIR}/packaging/changelog.gz
                   COMMAND gzip -9n -c ${CMAKE_BINARY_DIR}/packaging/changelog >
                           ${CMAKE_BINARY_DIR}/packaging/changelog.gz
                   DEPENDS ${CMAKE_BINARY_DIR}/packaging/changelog)
add_custom_target(debian_changelog ALL DEPENDS ${CMAKE_BINARY_DIR}/packaging/changelog.gz)
install(FILES ${CMAKE_BINARY_DIR}/packaging/changelog.gz packaging/copyright
        DESTINATION ${CMAKE_INSTALL_DOCDIR})
file(WRITE ${CMAKE_BINARY_DIR}/packaging/conffiles
     "${CMAKE_INSTALL_FULL_SYSCONFDIR}/qbeam/qbeamd.json\n")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA ${PROJECT_SOURCE_DIR}/packaging/postinst
                                       ${PROJECT_SOURCE_DIR}/packaging/prerm
                                       ${PROJECT_SOURCE_DIR}/packaging/postrm
                                       ${CMAKE_BINARY_DIR}/packaging/conffiles)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
include(CPack)
