# The .sisp recording format, the replay PairSource, the recorder that writes pairs from
# any source, and raw stills (DNG and camera raw via LibRaw) to import into recordings.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBRAW REQUIRED IMPORTED_TARGET libraw)
add_library(stereoisp_replay STATIC recording.cpp replay_source.cpp recorder.cpp raw_still.cpp dng_tags.cpp)
target_include_directories(stereoisp_replay PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_replay PUBLIC stereoisp_isp stereoisp_proto PRIVATE stereoisp_common ZLIB::ZLIB spdlog::spdlog PkgConfig::LIBRAW)
