# The daemon: pipeline, configuration, publishing, service.
add_library(stereoisp_daemon STATIC pipeline.cpp publisher.cpp config.cpp)
target_include_directories(stereoisp_daemon PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_daemon PUBLIC stereoisp_isp stereoisp_replay stereoisp_capture stereoisp_proto
  stereoisp_common cppzmq spdlog::spdlog Threads::Threads)

add_executable(stereoispd main.cpp)
target_link_libraries(stereoispd PRIVATE stereoisp_daemon PkgConfig::SYSTEMD)
install(TARGETS stereoispd RUNTIME DESTINATION bin)
install(FILES stereoispd.service DESTINATION lib/systemd/system)
install(FILES stereoispd.conf DESTINATION /etc/stereoispd)
