# The `stereoisp` developer tool: synth, sub, info.
add_library(stereoisp_tools STATIC synth.cpp)
target_include_directories(stereoisp_tools PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_tools PUBLIC stereoisp_isp stereoisp_datasets stereoisp_replay)

add_executable(stereoisp main.cpp)
target_link_libraries(stereoisp PRIVATE stereoisp_tools stereoisp_clients stereoisp_common)
install(TARGETS stereoisp RUNTIME DESTINATION bin)
