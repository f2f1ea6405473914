# The .sisp recording format, the replay PairSource and the recorder that writes pairs from
# any source.
add_library(stereoisp_replay STATIC recording.cpp replay_source.cpp recorder.cpp)
target_include_directories(stereoisp_replay PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_replay PUBLIC stereoisp_isp stereoisp_proto PRIVATE ZLIB::ZLIB spdlog::spdlog)
