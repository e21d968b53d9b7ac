# The one place that sets the project's warning flags.
function(qbeam_set_warnings target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wsign-conversion
    -Wnon-virtual-dtor -Wold-style-cast -Wcast-align -Woverloaded-virtual
    -Wnull-dereference -Wdouble-promotion -Wimplicit-fallthrough)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # GCC 12 reports std::string concatenation as overlapping memcpy (GCC bug 105329).
    target_compile_options(${target} PRIVATE -Wno-restrict)
    if(QBEAM_SANITIZE)
      # With sanitizers GCC 12 reports <regex>'s std::function members as maybe-uninitialized,
      # and under TSan CLI11's string splitting as a null dereference inside libstdc++.
      target_compile_options(${target} PRIVATE -Wno-maybe-uninitialized)
      if(QBEAM_SANITIZE STREQUAL "thread")
        target_compile_options(${target} PRIVATE -Wno-null-dereference)
      endif()
    endif()
  endif()
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    # The thread contracts of qbeam/core/thread_safety.hpp, checked: a guarded member touched
    # without its mutex, or a loop-thread function called from another thread, does not compile.
    target_compile_options(${target} PRIVATE -Wthread-safety -Werror=thread-safety)
  endif()
  if(QBEAM_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
