# eadreg-sim: writes simulated LiDAR sequences in the KITTI odometry layout.
add_executable(eadreg-sim main.cpp)
target_link_libraries(eadreg-sim PRIVATE eadreg::eadreg)
target_compile_options(eadreg-sim PRIVATE ${EADREG_WARNINGS})
install(TARGETS eadreg-sim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
