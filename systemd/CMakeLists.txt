# systemd/: the service as a bench PC runs it. Paths in the unit follow the install prefix.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/qbeamd.service QBEAM_UNIT)
string(REPLACE "/usr/bin/qbeamd" "${CMAKE_INSTALL_FULL_BINDIR}/qbeamd" QBEAM_UNIT "${QBEAM_UNIT}")
string(REPLACE "/etc/qbeam/" "${CMAKE_INSTALL_FULL_SYSCONFDIR}/qbeam/" QBEAM_UNIT "${QBEAM_UNIT}")
string(REPLACE "/usr/share/doc/qbeam/" "${CMAKE_INSTALL_FULL_DOCDIR}/" QBEAM_UNIT "${QBEAM_UNIT}")
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/qbeamd.service "${QBEAM_UNIT}")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
             ${CMAKE_CURRENT_SOURCE_DIR}/qbeamd.service)

install(FILES ${CMAKE_CURRENT_BINARY_DIR}/qbeamd.service DESTINATION lib/systemd/system)
install(FILES qbeam.sysusers DESTINATION lib/sysusers.d RENAME qbeam.conf)
install(FILES qbeam.tmpfiles DESTINATION lib/tmpfiles.d RENAME qbeam.conf)
install(FILES 99-qbeam-arduino.rules DESTINATION lib/udev/rules.d)
install(FILES qbeamd.json DESTINATION ${CMAKE_INSTALL_FULL_SYSCONFDIR}/qbeam)
# Every document, so that the installed ones' links (HARDWARE.md, PARAMETERS.md, ...) resolve.
file(GLOB QBEAM_DOCS ${PROJECT_SOURCE_DIR}/docs/*.md)
# The source tree's layout (README.md beside docs/) keeps the relative links working.
install(FILES ${QBEAM_DOCS} ${PROJECT_SOURCE_DIR}/docs/paper_rig_search.csv
        DESTINATION ${CMAKE_INSTALL_DOCDIR}/docs)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/docs/figures/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/docs/figures
        FILES_MATCHING PATTERN "*.svg")
install(FILES ${PROJECT_SOURCE_DIR}/README.md ${PROJECT_SOURCE_DIR}/LICENSE
        DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(FILES ${PROJECT_SOURCE_DIR}/api/openapi.json DESTINATION ${CMAKE_INSTALL_DOCDIR}/api)
install(FILES ${PROJECT_SOURCE_DIR}/web/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR}/web)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/web/screenshots/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/web/screenshots
        FILES_MATCHING PATTERN "*.png")
install(DIRECTORY ${PROJECT_SOURCE_DIR}/examples/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/examples
        PATTERN "__pycache__" EXCLUDE)
# The dashboard's files, once built (into the build tree's web/dist).
install(DIRECTORY ${QBEAM_WEB_DIST}/ DESTINATION ${CMAKE_INSTALL_DATADIR}/qbeam/web
        OPTIONAL)
