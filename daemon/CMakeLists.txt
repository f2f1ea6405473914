# The daemon: pipeline, configuration, publishing, service.
# Sources by name (replay:, v4l2:, libcamera:), shared with `stereoisp record`.
add_library(stereoisp_sources STATIC sources.cpp)
target_include_directories(stereoisp_sources PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_sources PUBLIC stereoisp_replay stereoisp_capture stereoisp_common)

if(STEREOISP_FUZZ)
  return()  # the fuzz build takes the sources table only
endif()

add_library(stereoisp_daemon STATIC pipeline.cpp publisher.cpp config.cpp endpoint.cpp control.cpp service.cpp daemon.cpp)
target_include_directories(stereoisp_daemon PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_daemon PUBLIC stereoisp_isp stereoisp_sources stereoisp_proto
  stereoisp_common stereoisp_curve stereoisp_learned cppzmq spdlog::spdlog Threads::Threads PkgConfig::SYSTEMD
  opencv_imgcodecs opencv_imgproc)
# Where the shipped weights are found: beside the executable's prefix (share/stereoisp/models,
# so an installed or packaged tree is relocatable), else the source tree's.
set(STEREOISP_MODEL_DIR "${PROJECT_SOURCE_DIR}/models/weights" CACHE PATH "Folder of the shipped weights (.sispnet networks, .awb white balance)")
target_compile_definitions(stereoisp_daemon PRIVATE STEREOISP_MODEL_DIR="${STEREOISP_MODEL_DIR}")

add_executable(stereoispd main.cpp)
target_link_libraries(stereoispd PRIVATE stereoisp_daemon)

# The unit and the config are written at install time for the prefix installed to (also
# `cmake --install --prefix P` and the .deb's /usr), so systemd-analyze verify finds the paths.
# Under /usr the config goes to /etc.
install(TARGETS stereoispd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT daemon)
install(CODE "
  set(CMAKE_INSTALL_PREFIX_USED \"\${CMAKE_INSTALL_PREFIX}\")
  if(CMAKE_INSTALL_PREFIX_USED STREQUAL \"/usr\")
    set(CMAKE_INSTALL_FULL_SYSCONFDIR /etc)
  else()
    set(CMAKE_INSTALL_FULL_SYSCONFDIR \"\${CMAKE_INSTALL_PREFIX}/etc\")
  endif()
  set(CMAKE_INSTALL_FULL_BINDIR \"\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_BINDIR}\")
  set(STEREOISP_INSTALL_FULL_DOCDIR \"\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_DATADIR}/doc/stereoisp\")
  set(STEREOISP_INSTALL_FULL_MODELDIR \"\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_DATADIR}/stereoisp/models\")
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/stereoispd.service.in ${CMAKE_CURRENT_BINARY_DIR}/for-install/stereoispd.service @ONLY)
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/stereoispd.conf.in ${CMAKE_CURRENT_BINARY_DIR}/for-install/stereoispd.conf @ONLY)
  file(INSTALL DESTINATION \"\${CMAKE_INSTALL_PREFIX}/lib/systemd/system\" TYPE FILE
       FILES ${CMAKE_CURRENT_BINARY_DIR}/for-install/stereoispd.service)
  file(INSTALL DESTINATION \"\${CMAKE_INSTALL_FULL_SYSCONFDIR}/stereoispd\" TYPE FILE
       FILES ${CMAKE_CURRENT_BINARY_DIR}/for-install/stereoispd.conf)
" COMPONENT daemon)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/models/weights/ DESTINATION ${CMAKE_INSTALL_DATADIR}/stereoisp/models
  COMPONENT daemon FILES_MATCHING PATTERN "*.sispnet" PATTERN "*.awb" PATTERN "*.md" PATTERN "*.png" PATTERN "*.ckpt" EXCLUDE)
install(FILES ${PROJECT_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DATADIR}/doc/stereoisp COMPONENT daemon)
