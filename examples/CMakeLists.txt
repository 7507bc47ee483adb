file(GLOB EADREG_EXAMPLE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(source ${EADREG_EXAMPLE_SOURCES})
  get_filename_component(name ${source} NAME_WE)
  add_executable(example_${name} ${source})
  target_link_libraries(example_${name} PRIVATE eadreg::eadreg)
  target_compile_options(example_${name} PRIVATE ${EADREG_WARNINGS} ${EADREG_PROGRAM_FLAGS})
  target_compile_definitions(example_${name} PRIVATE EADREG_DEMO_MODEL="${PROJECT_SOURCE_DIR}/models/eadreg.eadw"
                                                     EIGEN_DONT_PARALLELIZE)
endforeach()
