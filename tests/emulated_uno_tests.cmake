# Read by ctest after the gtest tests are discovered, as tests/long_tests.cmake is. The one place
# that says which tests run on the emulated Uno (a "/Uno" variant, UnoRig.*, UnoCommission.* or
# UnoCommissionFromTheApi.*):
# they get the label `uno`, which the sanitized test presets leave out (CMakePresets.json), and
# declare both cores: simavr needs one to run the firmware in real time and the daemon it feeds
# the other.
# Beside another test the emulated board fell behind real time, its reports came late and the
# daemon latched no_sample or lost a step of a scripted walk (CI of 2026-12-18 and 2026-12-20).
# PROCESSORS 2 runs each alone. Each executable's tests keep its label (tests/CMakeLists.txt).
foreach(entry IN ITEMS "rig|qbeam_rig_tests" "api|qbeam_api_tests" "cli|qbeam_cli_tests")
  string(REPLACE "|" ";" parts "${entry}")
  list(GET parts 0 label)
  list(GET parts 1 target)
  foreach(name IN LISTS ${target}_TESTS)
    if(name MATCHES "/Uno( |$)|^Uno(Rig|Commission|CommissionFromTheApi)\\.")
      set_tests_properties("${name}" PROPERTIES LABELS "${label};uno" PROCESSORS 2)
    endif()
  endforeach()
endforeach()
