# Subscribers of the published stream (the C++ one behind `stereoisp sub`; python/ has an example).
add_library(stereoisp_clients STATIC subscriber.cpp)
target_include_directories(stereoisp_clients PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_clients PUBLIC stereoisp_proto cppzmq PRIVATE opencv_imgcodecs opencv_imgproc)
