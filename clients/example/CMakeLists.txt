# A client built against the installed package, as a user's would be:
#   cmake -S . -B build -DCMAKE_PREFIX_PATH=/usr (or the install prefix) && cmake --build build
cmake_minimum_required(VERSION 3.22)
project(print_stream CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(StereoIsp 0.2 REQUIRED)
add_executable(print_stream print_stream.cpp)
target_link_libraries(print_stream PRIVATE StereoIsp::clients)
