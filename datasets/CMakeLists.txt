# Readers for public stereo data layouts (Middlebury, KITTI, FlyingThings3D, ETH3D).
add_library(stereoisp_datasets STATIC stereo_dataset.cpp)
target_include_directories(stereoisp_datasets PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_datasets PUBLIC opencv_core PRIVATE opencv_imgcodecs opencv_imgproc)
