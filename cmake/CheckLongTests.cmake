# cmake -DBINARY_DIR=<build> -DLIST=tests/long_tests.cmake -P CheckLongTests.cmake
# Fails unless every "label|test" entry of LIST is a test of BINARY_DIR labelled `long`: a renamed
# or removed test would otherwise quietly drop out of the list.
file(STRINGS ${LIST} entries REGEX "^ *\"[a-z]+\\|[^\"]+\"")
set(missing "")
foreach(line IN LISTS entries)
  string(REGEX REPLACE "^ *\"[a-z]+\\|([^\"]+)\".*" "\\1" name "${line}")
  execute_process(COMMAND ${CMAKE_CTEST_COMMAND} --test-dir ${BINARY_DIR} -N -L long
                          -R "^${name}$" OUTPUT_VARIABLE listed RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0 OR NOT listed MATCHES "Total Tests: 1\n")
    list(APPEND missing "${name}")
  endif()
endforeach()
list(LENGTH entries count)
if(count EQUAL 0)
  message(FATAL_ERROR "${LIST}: no entries read")
endif()
if(missing)
  string(REPLACE ";" "\n  " missing "${missing}")
  message(FATAL_ERROR "${LIST}: these entries name no test labelled long in ${BINARY_DIR}:\n  ${missing}")
endif()
message(STATUS "${count} long tests, each labelled")
