# Restorer implementations backed by the LibTorch networks (isp/ stays torch-free).
add_library(stereoisp_learned STATIC learned_restorer.cpp)
target_include_directories(stereoisp_learned PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_learned PUBLIC stereoisp_isp PRIVATE stereoisp_models)
