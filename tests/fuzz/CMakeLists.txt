# libFuzzer targets for every parser of outside input (clang; QBEAM_FUZZ, set by the asan
# preset, which also compiles every library with -fsanitize=fuzzer-no-link for coverage).
# tests/fuzz/run runs each over its seed corpus for a given time.
foreach(target network_import q_import json_body config trial_request firmata calibration)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_libraries(fuzz_${target} PRIVATE qbeam_api_backend qbeam_commands qbeam::api)
  target_compile_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
endforeach()
