# Small helpers shared by the executables (command-line parsing, allocator tuning, machine description).
add_library(stereoisp_common STATIC cli.cpp allocator.cpp machine.cpp)
target_include_directories(stereoisp_common PUBLIC ${PROJECT_SOURCE_DIR})
