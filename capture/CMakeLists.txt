# Live sources of raw pairs: two V4L2 sensors paired by capture timestamp.
add_library(stereoisp_capture STATIC v4l2_camera.cpp)
target_include_directories(stereoisp_capture PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_capture PUBLIC stereoisp_isp)
