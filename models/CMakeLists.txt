# Learned restorers in LibTorch: DemosaicNet, Stereo DemosaicNet, their trainer, and the
# gradient fit of the white balance's histogram filter.
# Only these translation units include torch; the header is torch-free.
find_package(Torch REQUIRED)
add_library(stereoisp_models STATIC demosaicnet.cpp packed_unet.cpp trainer.cpp chroma_filter_fit.cpp)
target_include_directories(stereoisp_models PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_models PRIVATE ${TORCH_LIBRARIES})
target_compile_options(stereoisp_models PRIVATE -Wno-unused-parameter -Wno-sign-compare)
