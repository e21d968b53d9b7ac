# api/: JSON codecs for core types (the REST server joins them here).
add_library(qbeam_api src/json_codec.cpp)
add_library(qbeam::api ALIAS qbeam_api)
target_include_directories(qbeam_api PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(qbeam_api PUBLIC qbeam::core nlohmann_json::nlohmann_json)
qbeam_set_warnings(qbeam_api)
