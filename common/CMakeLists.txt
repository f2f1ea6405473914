# Small helpers shared by the executables (command-line parsing, allocator tuning, machine description,
# work isolated in a child process).
add_library(stereoisp_common STATIC cli.cpp allocator.cpp machine.cpp isolated_call.cpp)
target_include_directories(stereoisp_common PUBLIC ${PROJECT_SOURCE_DIR})
# CURVE key files (daemon, clients, keygen): needs only libzmq.
add_library(stereoisp_curve STATIC curve_keys.cpp)
target_include_directories(stereoisp_curve PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/stereoisp>)
target_link_libraries(stereoisp_curve PUBLIC cppzmq)
set_target_properties(stereoisp_curve PROPERTIES POSITION_INDEPENDENT_CODE ON)
