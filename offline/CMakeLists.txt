# Offline code around the ISP core: PROTOCOL.md's raw synthesis, the trainers' samples and the
# quality measures. The tools, tests and benchmarks link it; the daemon and the capture and
# replay sources never do (a runtime file that included these headers would not link).
add_library(stereoisp_offline STATIC synthesis.cpp training_data.cpp metrics.cpp)
target_include_directories(stereoisp_offline PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_offline PUBLIC stereoisp_isp PRIVATE opencv_imgproc)
