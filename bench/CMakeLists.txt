# Benchmarks print figures; no test asserts on time.
find_package(benchmark REQUIRED)
add_executable(pipeline_bench pipeline_bench.cpp)
target_link_libraries(pipeline_bench PRIVATE stereoisp_daemon stereoisp_offline stereoisp_datasets stereoisp_common stereoisp_learned benchmark::benchmark)
target_compile_definitions(pipeline_bench PRIVATE STEREOISP_DATA_DIR="${STEREOISP_DATA_DIR}"
  STEREOISP_SINGLE_MODEL="${PROJECT_SOURCE_DIR}/models/weights/realtime_u3w16.sispnet"
  STEREOISP_PREVIOUS_MODEL="${PROJECT_SOURCE_DIR}/models/weights/single_d5w32.sispnet"
  STEREOISP_QUALITY_MODEL="${PROJECT_SOURCE_DIR}/models/weights/quality_u4w32.sispnet"
  STEREOISP_AWB_MODEL="${PROJECT_SOURCE_DIR}/models/weights/awb_linear.awb")
add_executable(network_bench network_bench.cpp)
target_link_libraries(network_bench PRIVATE stereoisp_models stereoisp_common)
