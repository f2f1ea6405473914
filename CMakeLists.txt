cmake_minimum_required(VERSION 3.22)
project(stereoisp VERSION 0.2.0 LANGUAGES CXX)
include(GNUInstallDirs)

# Layering (each folder one job, dependencies point one way):
#   proto/    schemas of published messages and of the recording file
#   isp/      core: Bayer formats, noise, stereo matching, warping, restorers (no networking, no device I/O)
#   datasets/ readers for the public stereo data layouts of PROTOCOL.md
#   replay/, capture/  sources of raw pairs (recorded file; V4L2 and libcamera sensors)
#   daemon/   pipeline, configuration, publishing, service
#   clients/  subscribers
#   tools/    the `stereoisp` command
#   packaging/ the client library's CMake package and pkg-config file, the .deb (CPack)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(STEREOISP_BUILD_TESTS "Build the GoogleTest suite" ON)
option(STEREOISP_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
# AddressSanitizer + UndefinedBehaviorSanitizer for everything built (scripts/sanitize.sh).
option(STEREOISP_SANITIZE "Build with ASan and UBSan" OFF)
if(STEREOISP_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
# ThreadSanitizer for the threaded parts, the pipeline and the publisher (scripts/tsan.sh).
option(STEREOISP_TSAN "Build with ThreadSanitizer" OFF)
if(STEREOISP_TSAN)
  if(STEREOISP_SANITIZE)
    message(FATAL_ERROR "STEREOISP_TSAN and STEREOISP_SANITIZE exclude each other: use two build folders")
  endif()
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()
# The parsers alone, with ASan + UBSan, and their libFuzzer targets (clang): scripts/fuzz.sh.
option(STEREOISP_FUZZ "Build only the input parsers and the fuzz targets of fuzz/" OFF)

set(STEREOISP_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "The shared data folder (PROTOCOL.md)")

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

find_package(Threads REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d photo aruco)
find_package(Protobuf REQUIRED)
find_package(cppzmq REQUIRED)
find_package(spdlog REQUIRED)
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
# cpp-httplib (Debian's libcpp-httplib-dev): the HTTP server of `stereoisp view`.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
# libcamera (Debian 12: 0.0.3) for the libcamera source; scripts/setup.sh installs it.
option(STEREOISP_WITH_LIBCAMERA "Build the libcamera source" ON)
if(STEREOISP_WITH_LIBCAMERA)
  pkg_check_modules(LIBCAMERA REQUIRED IMPORTED_TARGET libcamera)
endif()

if(STEREOISP_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
  foreach(folder common proto isp replay capture daemon clients fuzz)
    add_subdirectory(${folder})
  endforeach()
  return()
endif()

add_subdirectory(common)
add_subdirectory(proto)
add_subdirectory(isp)
add_subdirectory(offline)
add_subdirectory(models)
add_subdirectory(learned)
add_subdirectory(datasets)
add_subdirectory(replay)
add_subdirectory(capture)
add_subdirectory(daemon)
add_subdirectory(clients)
add_subdirectory(tools)

if(STEREOISP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(STEREOISP_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
add_subdirectory(packaging)
