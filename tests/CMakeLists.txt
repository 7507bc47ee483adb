# Every tests/test_*.cpp goes into one Catch2 executable per C++ standard
# (17 and 20), so that the headers are proven in both.
find_package(Catch2 2 REQUIRED)
include(Catch)

file(GLOB EADREG_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)

foreach(std 17 20)
  set(target eadreg_tests_cxx${std})
  add_executable(${target} test_main.cpp ${EADREG_TEST_SOURCES})
  set_target_properties(${target} PROPERTIES CXX_STANDARD ${std} CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
  target_link_libraries(${target} PRIVATE eadreg::eadreg Catch2::Catch2)
  # -O1: the suite compiles twice (C++17 and C++20) on 2-core CI machines,
  # and the optimisation level costs far more compile time than run time.
  target_compile_options(${target} PRIVATE ${EADREG_WARNINGS} -O1)
  target_compile_definitions(${target} PRIVATE
    EADREG_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    EADREG_PYTHON="${EADREG_PYTHON}"
    EADREG_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
  catch_discover_tests(${target} TEST_PREFIX "cxx${std}: " PROPERTIES TIMEOUT 600)
endforeach()

# The eadreg CLI's tests (tests/cli). The CLI is built only with
# EADREG_BUILD_EXAMPLES, and tools/ comes after tests/ in the top-level
# CMakeLists.txt, so if(TARGET eadreg_cli) would still be false here.
if(EADREG_BUILD_EXAMPLES)
  add_subdirectory(cli)
endif()

# Dump -> train -> export -> C++ golden replay -> register (tests/training_smoke.sh).
if(TARGET eadreg_cli AND TARGET eadreg-sim)
  add_test(NAME training_smoke
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/training_smoke.sh $<TARGET_FILE:eadreg-sim>
                   $<TARGET_FILE:eadreg_cli> $<TARGET_FILE:eadreg_tests_cxx17> ${EADREG_PYTHON} ${PROJECT_SOURCE_DIR})
  set_tests_properties(training_smoke PROPERTIES TIMEOUT 900)
endif()
