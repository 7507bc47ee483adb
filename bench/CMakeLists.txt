# One Google Benchmark program per bench/bench_*.cpp.
find_package(benchmark REQUIRED)
find_package(OpenMP)
file(GLOB EADREG_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(source ${EADREG_BENCH_SOURCES})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE eadreg::eadreg benchmark::benchmark)
  target_compile_options(${name} PRIVATE ${EADREG_WARNINGS} ${EADREG_PROGRAM_FLAGS})
  # Threads come from each call's thread count, never from inside Eigen.
  target_compile_definitions(${name} PRIVATE EADREG_BENCH_MODEL="${PROJECT_SOURCE_DIR}/models/eadreg.eadw"
                                             EADREG_BENCH_FPFH_MODEL="${PROJECT_SOURCE_DIR}/models/eadreg-fpfh.eadw"
                                             EIGEN_DONT_PARALLELIZE)
  if(OpenMP_CXX_FOUND)
    target_link_libraries(${name} PRIVATE OpenMP::OpenMP_CXX)
  endif()
endforeach()
