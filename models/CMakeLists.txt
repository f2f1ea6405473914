# Learned restorers in LibTorch: DemosaicNet, Stereo DemosaicNet, their trainer, and the
# gradient fit of the white balance's histogram filter.
# Only these translation units include torch; the header is torch-free.
find_package(Torch REQUIRED)
add_library(stereoisp_models STATIC demosaicnet.cpp packed_unet.cpp trainer.cpp chroma_filter_fit.cpp onednn_unet.cpp)
target_include_directories(stereoisp_models PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_models PRIVATE ${TORCH_LIBRARIES})
# The U-Net's fused CPU inference (onednn_unet.h) needs oneDNN's headers: the library is the
# one LibTorch links (Debian's libdnnl2); without libdnnl-dev the LibTorch path runs alone.
find_path(DNNL_INCLUDE_DIR oneapi/dnnl/dnnl.hpp)
find_library(DNNL_LIBRARY dnnl)
if(DNNL_INCLUDE_DIR AND DNNL_LIBRARY)
  # Its own passes (input, skip additions, output) share oneDNN's OpenMP threads: -fopenmp
  # for that file alone, the torch translation units stay as they were.
  find_package(OpenMP REQUIRED)
  set_source_files_properties(onednn_unet.cpp PROPERTIES COMPILE_DEFINITIONS STEREOISP_WITH_ONEDNN
                              COMPILE_OPTIONS "${OpenMP_CXX_FLAGS}")
  target_include_directories(stereoisp_models PRIVATE ${DNNL_INCLUDE_DIR})
  target_link_libraries(stereoisp_models PRIVATE ${DNNL_LIBRARY} ${OpenMP_CXX_LIBRARIES})
  message(STATUS "oneDNN: ${DNNL_LIBRARY} (fused U-Net inference)")
else()
  message(STATUS "oneDNN headers not found: the U-Net runs through LibTorch only")
endif()
target_compile_options(stereoisp_models PRIVATE -Wno-unused-parameter -Wno-sign-compare)
