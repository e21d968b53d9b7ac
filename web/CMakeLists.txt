# web/: the dashboard, assembled into web/dist (its sources and uPlot from node_modules) with Node.
find_program(NODE node)
if(NODE AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/node_modules/uplot)
  file(GLOB QBEAM_WEB_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*)
  add_custom_command(
    OUTPUT ${CMAKE_CURRENT_SOURCE_DIR}/dist/index.html
    COMMAND ${NODE} ${CMAKE_CURRENT_SOURCE_DIR}/build.mjs
    DEPENDS ${QBEAM_WEB_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/build.mjs
            ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
    COMMENT "Assembling the dashboard in web/dist")
  add_custom_target(web ALL DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/dist/index.html)
else()
  message(WARNING "node or web/node_modules missing (run .ci/install-deps): no dashboard")
endif()
