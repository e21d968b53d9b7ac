# Read by ctest after the gtest tests are discovered (tests/CMakeLists.txt adds it to the
# directory's TEST_INCLUDE_FILES). Every test here judges wall-clock time with
# tests/support/timing_judge.hpp: pass, fail, or inconclusive when it missed a bound while the
# machine stalled. Each requires the fixture `timing`: timing.reset clears the records before the
# first of them, and timing.retry runs each inconclusive one again, alone, after the last of them.
# docs/DEVELOPING.md lists them with their bounds. lint.timing_tests fails when an entry names no
# test of the build, so the list cannot rot silently.
set(qbeam_timing_tests
    "Api.AModeAskedWhileASessionEndsHoldsAndUploadsWait"
    "Api.SlowLorisClientsAndIdleConnectionsDoNotStarveTheApi"
    "Api.TheLoopKeepsItsPeriodWhileTheApiIsHammered"
    "Boards/RigApi.APulledCableLatchesSafeKeepsWhatWasLearnedAndReconnects/Fake"
    "Boards/RigApi.APulledCableLatchesSafeKeepsWhatWasLearnedAndReconnects/Uno"
    "IdentificationApi.TheDaemonIdentifiesTheFakeBoardThroughTheSerialPath"
    "IdentifyOnTheRig.TheFitRecoversTheBoardsParametersThroughTheSerialPath"
    "Serve.SigtermLevelsStopsAndExitsZeroWithinASecond"
    "Serve.WatchdogPingsAtHalfTheIntervalAndStopWhileTheLoopStalls"
    "TelemetryHistory.AWaitEndsWithANewSampleOrAtClose")
# A parameterised test's ctest name has its parameter after it ("…/Fake  # GetParam() = …"), so
# each entry is matched against the discovered names of every test binary (<target>_TESTS, as in
# emulated_uno_tests.cmake). Every test of those binaries comes before timing.retry (DEPENDS
# orders, it does not require a pass), and so do the suite's long scripted tests: the retry runs
# after the rest of the suite, alone (RUN_SERIAL).
set(qbeam_suite docs.commands browser.dashboard api.contract uno.walkthrough lint.clang_tidy)
add_test(timing.reset ${QBEAM_CMAKE} -E rm -rf ${QBEAM_BUILD_DIR}/test-output/timing)
set_tests_properties(timing.reset PROPERTIES FIXTURES_SETUP timing LABELS timing)
add_test(timing.retry ${QBEAM_PYTHON} ${CMAKE_CURRENT_LIST_DIR}/timing_retry.py ${QBEAM_BUILD_DIR})
# COST 0 as well: with no history, ctest starts it last.
set_tests_properties(timing.retry PROPERTIES FIXTURES_CLEANUP timing RUN_SERIAL TRUE LABELS timing
                                             COST 0 TIMEOUT 900)
foreach(target IN ITEMS qbeam_unit_tests qbeam_allocation_tests qbeam_rt_tests qbeam_daemon_tests
                        qbeam_rig_tests qbeam_loop_allocation_tests qbeam_cli_tests
                        qbeam_api_unit_tests qbeam_api_tests)
  foreach(test IN LISTS ${target}_TESTS)
    list(APPEND qbeam_suite "${test}")
    string(REGEX REPLACE "  # .*$" "" base "${test}")
    list(FIND qbeam_timing_tests "${base}" at)
    if(at GREATER -1)
      set_tests_properties("${test}" PROPERTIES FIXTURES_REQUIRED timing)
    endif()
  endforeach()
endforeach()
set_tests_properties(timing.retry PROPERTIES DEPENDS "${qbeam_suite}")
