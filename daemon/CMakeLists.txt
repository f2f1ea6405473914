# The daemon: pipeline, configuration, publishing, service.
# Sources by name (replay:, v4l2:, libcamera:), shared with `stereoisp record`.
add_library(stereoisp_sources STATIC sources.cpp)
target_include_directories(stereoisp_sources PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_sources PUBLIC stereoisp_replay stereoisp_capture stereoisp_common)

if(STEREOISP_FUZZ)
  return()  # the fuzz build takes the sources table only
endif()

add_library(stereoisp_daemon STATIC pipeline.cpp publisher.cpp config.cpp)
target_include_directories(stereoisp_daemon PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_daemon PUBLIC stereoisp_isp stereoisp_sources stereoisp_proto
  stereoisp_common stereoisp_learned cppzmq spdlog::spdlog Threads::Threads)
# Where the shipped weights are found: the source tree, or the installed copy.
set(STEREOISP_MODEL_DIR "${PROJECT_SOURCE_DIR}/models/weights" CACHE PATH "Folder of the shipped .sispnet weights")
target_compile_definitions(stereoisp_daemon PRIVATE STEREOISP_MODEL_DIR="${STEREOISP_MODEL_DIR}")

add_executable(stereoispd main.cpp)
target_link_libraries(stereoispd PRIVATE stereoisp_daemon PkgConfig::SYSTEMD)
install(TARGETS stereoispd RUNTIME DESTINATION bin)
install(FILES stereoispd.service DESTINATION lib/systemd/system)
install(FILES stereoispd.conf DESTINATION /etc/stereoispd)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/models/weights/ DESTINATION share/stereoisp/models FILES_MATCHING PATTERN "*.sispnet"
  PATTERN "*.md" PATTERN "*.png" PATTERN "*.ckpt" EXCLUDE)
