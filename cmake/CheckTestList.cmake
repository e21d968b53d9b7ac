# cmake -DBINARY_DIR=<build> -DLIST=<file> -DKIND=long|timing -P CheckTestList.cmake
# Fails unless every entry of LIST names a test of BINARY_DIR that has what the list gives it: a
# renamed or removed test would otherwise quietly drop out of the list.
# - long (tests/long_tests.cmake, entries "label|test"): the test is labelled `long` (-FA: the
#   fixtures a timing test requires are not counted with it).
# - timing (tests/timing_tests.cmake, entries "Suite.Test"): the test requires the fixture
#   `timing` (a parameterised test's ctest name has "  # GetParam() = …" after it).
if(KIND STREQUAL "long")
  file(STRINGS ${LIST} entries REGEX "^ *\"[a-z]+\\|[^\"]+\"")
elseif(KIND STREQUAL "timing")
  file(STRINGS ${LIST} entries REGEX "^ *\"[A-Za-z/]+\\.[^\"]+\"")
else()
  message(FATAL_ERROR "KIND must be long or timing, not '${KIND}'")
endif()
set(missing "")
foreach(line IN LISTS entries)
  if(KIND STREQUAL "long")
    string(REGEX REPLACE "^ *\"[a-z]+\\|([^\"]+)\".*" "\\1" name "${line}")
    execute_process(COMMAND ${CMAKE_CTEST_COMMAND} --test-dir ${BINARY_DIR} -N -L long -FA ".*"
                            -R "^${name}$" OUTPUT_VARIABLE listed RESULT_VARIABLE rc)
    set(ok FALSE)
    if(rc EQUAL 0 AND listed MATCHES "Total Tests: 1\n")
      set(ok TRUE)
    endif()
  else()
    string(REGEX REPLACE "^ *\"([^\"]+)\".*" "\\1" name "${line}")
    execute_process(COMMAND ${CMAKE_CTEST_COMMAND} --test-dir ${BINARY_DIR} --show-only=json-v1
                            -R "^${name}(  #|$)" OUTPUT_VARIABLE listed RESULT_VARIABLE rc)
    set(ok FALSE)
    if(rc EQUAL 0 AND listed MATCHES "\"FIXTURES_REQUIRED\"[^]]*\"timing\"")
      set(ok TRUE)
    endif()
  endif()
  if(NOT ok)
    list(APPEND missing "${name}")
  endif()
endforeach()
list(LENGTH entries count)
if(count EQUAL 0)
  message(FATAL_ERROR "${LIST}: no entries read")
endif()
if(missing)
  string(REPLACE ";" "\n  " missing "${missing}")
  message(FATAL_ERROR "${LIST}: these entries name no ${KIND} test in ${BINARY_DIR}:\n  ${missing}")
endif()
message(STATUS "${count} ${KIND} tests, each as listed")
