# The eadreg command-line tool: register, eval, dump.
add_executable(eadreg_cli main.cpp)
set_target_properties(eadreg_cli PROPERTIES OUTPUT_NAME eadreg)
target_link_libraries(eadreg_cli PRIVATE eadreg::eadreg)
find_package(PNG REQUIRED)
target_link_libraries(eadreg_cli PRIVATE PNG::PNG)
target_compile_options(eadreg_cli PRIVATE ${EADREG_WARNINGS} ${EADREG_PROGRAM_FLAGS})
# Parallelism is per call (--threads), never inside Eigen products.
target_compile_definitions(eadreg_cli PRIVATE EIGEN_DONT_PARALLELIZE)
find_package(OpenMP)
if(OpenMP_CXX_FOUND)
  target_link_libraries(eadreg_cli PRIVATE OpenMP::OpenMP_CXX)
endif()
# Where the tool looks for its default model when --weights is not given.
target_compile_definitions(eadreg_cli PRIVATE
  EADREG_INSTALLED_MODEL="${CMAKE_INSTALL_FULL_DATADIR}/eadreg/eadreg.eadw"
  EADREG_SOURCE_MODEL="${PROJECT_SOURCE_DIR}/models/eadreg.eadw")
install(TARGETS eadreg_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
