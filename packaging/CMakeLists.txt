# What users build against and install: the client library (subscriber, CURVE keys, the
# generated schema code) as a CMake package (find_package(StereoIsp)) and a pkg-config file
# (stereoisp-client), the .proto files and the Python modules, and a .deb of it all (CPack).
include(CMakePackageConfigHelpers)

install(TARGETS stereoisp_clients stereoisp_curve stereoisp_proto EXPORT StereoIspTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT client)
install(FILES ${PROJECT_SOURCE_DIR}/clients/subscriber.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/stereoisp/clients
  COMPONENT client)
install(FILES ${PROJECT_SOURCE_DIR}/common/curve_keys.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/stereoisp/common
  COMPONENT client)
install(FILES ${PROJECT_SOURCE_DIR}/proto/image_message.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/stereoisp/proto
  COMPONENT client)
install(DIRECTORY ${PROJECT_BINARY_DIR}/proto/gen/stereoisp/v1/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/stereoisp/stereoisp/v1
  COMPONENT client FILES_MATCHING PATTERN "*.pb.h")
install(DIRECTORY ${PROJECT_SOURCE_DIR}/proto/stereoisp/v1/ DESTINATION ${CMAKE_INSTALL_DATADIR}/stereoisp/proto/stereoisp/v1
  COMPONENT client FILES_MATCHING PATTERN "*.proto")
# Python: the generated modules where Debian's python3 finds them, and the example subscriber.
install(DIRECTORY ${PROJECT_BINARY_DIR}/python/stereoisp DESTINATION lib/python3/dist-packages COMPONENT client
  FILES_MATCHING PATTERN "*.py")
install(FILES ${PROJECT_SOURCE_DIR}/clients/python/subscribe.py ${PROJECT_SOURCE_DIR}/clients/example/CMakeLists.txt
  ${PROJECT_SOURCE_DIR}/clients/example/print_stream.cpp DESTINATION ${CMAKE_INSTALL_DATADIR}/doc/stereoisp/examples
  COMPONENT client)

install(EXPORT StereoIspTargets NAMESPACE StereoIsp:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/StereoIsp COMPONENT client)
configure_package_config_file(StereoIspConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/StereoIspConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/StereoIsp)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/StereoIspConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/StereoIspConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/StereoIspConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/StereoIsp COMPONENT client)
configure_file(stereoisp-client.pc.in ${CMAKE_CURRENT_BINARY_DIR}/stereoisp-client.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/stereoisp-client.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig COMPONENT client)

# The .deb: `cpack -G DEB` in the build folder (scripts/package.sh). Dependencies come from the
# binaries (dpkg-shlibdeps) plus what the client headers need.
set(CPACK_PACKAGE_NAME stereoisp)
set(CPACK_PACKAGE_VENDOR "StereoISP")
set(CPACK_PACKAGE_CONTACT "StereoISP maintainers <stereoisp@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "Stereo raw camera daemon: two raw Bayer views to clean RGB and disparity over ZeroMQ")
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_GENERATOR DEB)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION video)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "libprotobuf-dev, libzmq3-dev, cppzmq-dev, libopencv-dev, python3-protobuf, python3-zmq")
# `--tuning imx219` reads the sensor tuning files libcamera-ipa installs.
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "libcamera-ipa")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA "${CMAKE_CURRENT_SOURCE_DIR}/debian/postinst;${CMAKE_CURRENT_SOURCE_DIR}/debian/prerm;${CMAKE_CURRENT_SOURCE_DIR}/debian/conffiles")
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
include(CPack)
