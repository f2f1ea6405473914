# Subscribers of the published stream (the C++ one behind `stereoisp sub`; python/ has an example).
add_library(stereoisp_clients STATIC subscriber.cpp)
target_include_directories(stereoisp_clients PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/stereoisp>)
set_target_properties(stereoisp_clients PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_link_libraries(stereoisp_clients PUBLIC stereoisp_proto stereoisp_curve cppzmq PRIVATE opencv_imgcodecs opencv_imgproc)
