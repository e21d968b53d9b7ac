# api/: JSON codecs for core types and the REST server over a Backend.
# The OpenAPI document is a source file of its own, compiled in as a string.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json QBEAM_OPENAPI_DOCUMENT)
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/src/openapi_document.cpp.in
               ${CMAKE_CURRENT_BINARY_DIR}/openapi_document.cpp @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
             ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json)

add_library(qbeam_api src/json_codec.cpp src/metrics_writer.cpp src/request_guard.cpp src/rest_server.cpp
                      ${CMAKE_CURRENT_BINARY_DIR}/openapi_document.cpp)
add_library(qbeam::api ALIAS qbeam_api)
target_include_directories(qbeam_api PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(qbeam_api PUBLIC qbeam::core nlohmann_json::nlohmann_json
                                PRIVATE PkgConfig::HTTPLIB Threads::Threads)
qbeam_set_warnings(qbeam_api)
# The document is one string literal of about 80 KB; clang warns past the 64 KiB a compiler must
# support (both GCC and clang take it whole).
set_source_files_properties(${CMAKE_CURRENT_BINARY_DIR}/openapi_document.cpp
                            PROPERTIES COMPILE_OPTIONS -Wno-overlength-strings)
