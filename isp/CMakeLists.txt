# The ISP core: everything between raw samples and RGB + disparity. No networking and no
# device I/O, so it builds and runs anywhere the pipeline or a trainer needs it.
add_library(stereoisp_isp STATIC
  bayer_format.cpp
  noise.cpp
  mosaic.cpp
  demosaic.cpp
  stereo_matcher.cpp
  nonlocal_means.cpp
  semi_global_matching.cpp
  warp.cpp
  restorer.cpp
  self_ensemble.cpp
  fusion.cpp
  network_input.cpp
  classic.cpp
  stereo_rig.cpp
  calibration_file.cpp
  rectification.cpp
  colour.cpp
  white_balance.cpp
  lens_shading.cpp
  defective_pixels.cpp
  auto_exposure.cpp
  colour_tuning.cpp)
target_include_directories(stereoisp_isp PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_isp PUBLIC opencv_core opencv_imgproc PRIVATE opencv_calib3d opencv_photo)
# The fusion's per-sample loops divide in both arms of a select, and the non-local means drops
# small weights by one; GCC vectorises such loops only when it may assume floating-point
# operations do not trap (nothing here enables FP traps).
set_source_files_properties(fusion.cpp nonlocal_means.cpp semi_global_matching.cpp PROPERTIES COMPILE_OPTIONS -fno-trapping-math)
