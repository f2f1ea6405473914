# libFuzzer targets for every parser of outside input (built with STEREOISP_FUZZ, clang).
# scripts/fuzz.sh builds and runs them on the committed seed corpus in fuzz/corpus/.
foreach(target recording config calibration messages dng gain_map awb)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_include_directories(fuzz_${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
endforeach()
target_link_libraries(fuzz_recording PRIVATE stereoisp_replay)
target_link_libraries(fuzz_config PRIVATE stereoisp_sources)
target_link_libraries(fuzz_calibration PRIVATE stereoisp_isp)
target_link_libraries(fuzz_messages PRIVATE stereoisp_clients)
target_link_libraries(fuzz_dng PRIVATE stereoisp_replay)
target_link_libraries(fuzz_gain_map PRIVATE stereoisp_replay)
target_link_libraries(fuzz_awb PRIVATE stereoisp_isp)
