# Live sources of raw pairs: cameras (V4L2 through a device seam the tests emulate, libcamera)
# and the component that pairs two of them.
add_library(stereoisp_capture STATIC video_device.cpp v4l2_formats.cpp v4l2_camera.cpp device_list.cpp
  paired_source.cpp sensor_gain_law.cpp sensor_subdevice.cpp media_pipeline.cpp)
target_include_directories(stereoisp_capture PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_capture PUBLIC stereoisp_isp spdlog::spdlog Threads::Threads)

if(LIBCAMERA_FOUND)
  target_sources(stereoisp_capture PRIVATE libcamera_formats.cpp libcamera_camera.cpp)
  target_link_libraries(stereoisp_capture PUBLIC PkgConfig::LIBCAMERA)
  target_compile_definitions(stereoisp_capture PUBLIC STEREOISP_WITH_LIBCAMERA=1)
endif()
