# Subscribers of the published stream (the C++ one behind `stereoisp sub`; python/ has an example).
add_library(stereoisp_clients STATIC subscriber.cpp)
target_include_directories(stereoisp_clients PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/stereoisp>)
set_target_properties(stereoisp_clients PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_link_libraries(stereoisp_clients PUBLIC stereoisp_proto stereoisp_curve cppzmq PRIVATE opencv_imgcodecs opencv_imgproc)

if(STEREOISP_FUZZ)
  return()  # the fuzz build takes the message decoding only
endif()
# `stereoisp view`: the live page (plain HTML + JS in viewer/, embedded at build time) and its
# HTTP server (cpp-httplib, Debian's libcpp-httplib-dev).
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/viewer/index.html)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/viewer/index.html VIEWER_PAGE)
configure_file(viewer_page.h.in ${CMAKE_CURRENT_BINARY_DIR}/gen/clients/viewer_page.h @ONLY)
add_library(stereoisp_viewer STATIC viewer.cpp)
target_include_directories(stereoisp_viewer PUBLIC ${PROJECT_SOURCE_DIR} PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/gen)
target_link_libraries(stereoisp_viewer PUBLIC stereoisp_clients PRIVATE PkgConfig::HTTPLIB opencv_imgcodecs opencv_imgproc
  Threads::Threads)
