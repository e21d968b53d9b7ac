# Read by ctest after the gtest tests are discovered, as tests/long_tests.cmake is. Every test on
# the emulated Uno (a "/Uno" variant, or UnoRig.*) declares both cores: simavr needs one to run
# the firmware in real time and the daemon it feeds the other. Beside another test the emulated
# board fell behind real time, its reports came late and the daemon latched no_sample or lost a
# step of a scripted walk (CI of 2026-12-18 and 2026-12-20). PROCESSORS 2 runs each alone.
foreach(list_name IN ITEMS qbeam_rig_tests_TESTS qbeam_api_tests_TESTS qbeam_cli_tests_TESTS)
  foreach(name IN LISTS ${list_name})
    if(name MATCHES "/Uno( |$)|^UnoRig\\.")
      set_tests_properties("${name}" PROPERTIES PROCESSORS 2)
    endif()
  endforeach()
endforeach()
