# GoogleTest suite. Unit tests link only the libraries they test; the end-to-end test runs
# the real executables over real ZeroMQ sockets.
find_package(GTest REQUIRED)
include(GoogleTest)


function(stereoisp_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE STEREOISP_DATA_DIR="${STEREOISP_DATA_DIR}"
    STEREOISP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

stereoisp_test(test_isp test_bayer_format.cpp test_mosaic.cpp test_noise.cpp test_demosaic.cpp test_warp.cpp
  test_matcher.cpp test_semi_global_matching.cpp test_nonlocal_means.cpp test_metrics.cpp test_fusion.cpp test_restorer.cpp test_rectification.cpp test_colour.cpp
  test_white_balance.cpp test_self_ensemble.cpp test_lens_shading.cpp test_defective_pixels.cpp
  test_auto_exposure.cpp test_colour_tuning.cpp)
target_link_libraries(test_isp PRIVATE stereoisp_isp stereoisp_offline)

stereoisp_test(test_replay test_recording.cpp test_replay_source.cpp test_datasets.cpp test_isolated_call.cpp)
target_link_libraries(test_replay PRIVATE stereoisp_replay stereoisp_datasets stereoisp_common ZLIB::ZLIB)

stereoisp_test(test_daemon test_channel.cpp test_config.cpp test_publish.cpp test_v4l2.cpp test_pipeline.cpp test_service.cpp)
target_link_libraries(test_daemon PRIVATE stereoisp_daemon stereoisp_clients stereoisp_models)

stereoisp_test(test_capture test_capture.cpp emulated_v4l2.cpp test_libcamera.cpp)
target_link_libraries(test_capture PRIVATE stereoisp_daemon opencv_imgcodecs)

find_package(TIFF REQUIRED)
stereoisp_test(test_end_to_end test_end_to_end.cpp test_record.cpp test_import.cpp test_bench.cpp dng_writer.cpp
  test_viewer.cpp)
target_link_libraries(test_end_to_end PRIVATE stereoisp_replay stereoisp_isp stereoisp_offline stereoisp_datasets stereoisp_viewer opencv_imgcodecs opencv_calib3d
  opencv_aruco TIFF::TIFF PkgConfig::HTTPLIB)
target_compile_definitions(test_end_to_end PRIVATE
  STEREOISPD_PATH="$<TARGET_FILE:stereoispd>" STEREOISP_PATH="$<TARGET_FILE:stereoisp>"
  STEREOISP_SINGLE_MODEL="${PROJECT_SOURCE_DIR}/models/weights/realtime_u3w16.sispnet"
  STEREOISP_PYTHON_DIR="${CMAKE_BINARY_DIR}/python"
  STEREOISP_PYTHON_EXAMPLE="${PROJECT_SOURCE_DIR}/clients/python/subscribe.py"
  STEREOISP_SAMPLE_RECORDING="${PROJECT_SOURCE_DIR}/data/sample/artl_p100.sisp")
add_dependencies(test_end_to_end stereoispd stereoisp)

stereoisp_test(test_models test_models.cpp test_packed_unet.cpp)
target_link_libraries(test_models PRIVATE stereoisp_models stereoisp_learned stereoisp_isp stereoisp_offline stereoisp_replay)
# test_packed_unet reaches into the network's layers (zeroes the head), so it sees LibTorch.
find_package(Torch REQUIRED)
target_link_libraries(test_models PRIVATE ${TORCH_LIBRARIES})
target_compile_options(test_models PRIVATE -Wno-unused-parameter -Wno-sign-compare)
if(DNNL_INCLUDE_DIR AND DNNL_LIBRARY)  # found by models/: the fused engine must then be there
  target_compile_definitions(test_models PRIVATE STEREOISP_EXPECT_ONEDNN)
endif()

# What users install: the prefix install (unit verified and rated by systemd-analyze, the CMake
# package and pkg-config file used by an example client, the daemon relocated) and the .deb.
add_test(NAME Install.PrefixUnitPackageAndRelocatedDaemon
  COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-install.sh install ${CMAKE_BINARY_DIR})
add_test(NAME Install.DebianPackage COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-install.sh deb ${CMAKE_BINARY_DIR})
set_tests_properties(Install.PrefixUnitPackageAndRelocatedDaemon Install.DebianPackage PROPERTIES TIMEOUT 600
  RESOURCE_LOCK install)
