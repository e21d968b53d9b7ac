# web/: the dashboard, assembled into the build tree (web/dist there: its sources and uPlot from
# node_modules) with Node. The source tree is never written.
find_program(NODE node)
# The version is CMake's PROJECT_VERSION; package.json must say the same.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/package.json QBEAM_WEB_PACKAGE)
string(JSON QBEAM_WEB_VERSION GET "${QBEAM_WEB_PACKAGE}" version)
if(NOT QBEAM_WEB_VERSION STREQUAL PROJECT_VERSION)
  message(FATAL_ERROR "web/package.json says version ${QBEAM_WEB_VERSION}, the project "
                      "${PROJECT_VERSION} (CMakeLists.txt): make them agree")
endif()
set(QBEAM_WEB_DIST ${CMAKE_CURRENT_BINARY_DIR}/dist CACHE INTERNAL "The built dashboard")
if(NODE AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/node_modules/uplot)
  file(GLOB QBEAM_WEB_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*)
  add_custom_command(
    OUTPUT ${QBEAM_WEB_DIST}/index.html
    COMMAND ${NODE} ${CMAKE_CURRENT_SOURCE_DIR}/build.mjs ${QBEAM_WEB_DIST}
    DEPENDS ${QBEAM_WEB_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/build.mjs
            ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
    COMMENT "Assembling the dashboard in ${QBEAM_WEB_DIST}")
  add_custom_target(web ALL DEPENDS ${QBEAM_WEB_DIST}/index.html)
else()
  message(WARNING "node or web/node_modules missing (run .ci/install-deps): no dashboard")
endif()
