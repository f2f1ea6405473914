# The `stereoisp` developer tool: synth, sub, ctl, keygen, info, noise, shading, record, import, devices, rig, calibrate, train, fit-awb, eval, bench.
add_library(stereoisp_tools STATIC synth.cpp train.cpp training_set.cpp fit_awb.cpp eval.cpp capture_tools.cpp calibrate.cpp import.cpp bench.cpp control_tools.cpp)
target_include_directories(stereoisp_tools PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(stereoisp_tools PUBLIC stereoisp_isp stereoisp_offline stereoisp_datasets stereoisp_replay stereoisp_models stereoisp_learned stereoisp_sources stereoisp_daemon stereoisp_common opencv_imgcodecs opencv_calib3d opencv_aruco)

add_executable(stereoisp main.cpp)
target_link_libraries(stereoisp PRIVATE stereoisp_tools stereoisp_clients stereoisp_viewer stereoisp_common)
install(TARGETS stereoisp RUNTIME DESTINATION bin)
