# The .sisp recording format and the replay PairSource.
add_library(stereoisp_replay STATIC recording.cpp replay_source.cpp)
target_include_directories(stereoisp_replay PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_replay PUBLIC stereoisp_isp stereoisp_proto PRIVATE ZLIB::ZLIB)
