cmake_minimum_required(VERSION 3.16)
project(eadreg VERSION 0.1.0 LANGUAGES CXX)

# Options default ON only when eadreg is the top-level project, so that a
# consumer using add_subdirectory() builds nothing it did not ask for.
if(CMAKE_CURRENT_SOURCE_DIR STREQUAL CMAKE_SOURCE_DIR)
  set(EADREG_TOP_LEVEL ON)
else()
  set(EADREG_TOP_LEVEL OFF)
endif()
option(EADREG_BUILD_TESTS "Build the Catch2 tests" ${EADREG_TOP_LEVEL})
option(EADREG_BUILD_EXAMPLES "Build the examples and the eadreg CLI" ${EADREG_TOP_LEVEL})
option(EADREG_BUILD_BENCHMARKS "Build the Google Benchmark programs" ${EADREG_TOP_LEVEL})
option(EADREG_BUILD_PYTHON "Build the eadreg Python module (pybind11, docs/python.md)" ${EADREG_TOP_LEVEL})
option(EADREG_NATIVE "Compile eadreg's own programs (CLI, benchmarks) with -march=native" ${EADREG_TOP_LEVEL})
option(EADREG_WERROR "Treat warnings as errors in eadreg's own targets" OFF)

# Release by default for our own builds only; a consumer's build type is theirs.
if(EADREG_TOP_LEVEL AND NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nanoflann REQUIRED)

add_library(eadreg INTERFACE)
add_library(eadreg::eadreg ALIAS eadreg)
target_compile_features(eadreg INTERFACE cxx_std_17)
target_include_directories(eadreg INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(eadreg INTERFACE Eigen3::Eigen nanoflann::nanoflann)

install(DIRECTORY include/eadreg DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS eadreg EXPORT eadregTargets)
install(EXPORT eadregTargets NAMESPACE eadreg::
        DESTINATION ${CMAKE_INSTALL_DATADIR}/eadreg/cmake)
configure_package_config_file(cmake/eadregConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/eadregConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_DATADIR}/eadreg/cmake)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/eadregConfigVersion.cmake
  COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/eadregConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/eadregConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_DATADIR}/eadreg/cmake)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/models)
  install(DIRECTORY models/ DESTINATION ${CMAKE_INSTALL_DATADIR}/eadreg FILES_MATCHING PATTERN "*.eadw")
endif()

# Warnings for our own targets only (never added to the INTERFACE target).
set(EADREG_WARNINGS -Wall -Wextra -Wpedantic)
if(EADREG_WERROR)
  list(APPEND EADREG_WARNINGS -Werror)
endif()
set(EADREG_PROGRAM_FLAGS "")
if(EADREG_NATIVE)
  # GCC 12 reports false (maybe-)uninitialized warnings inside avx512fintrin.h when
  # Eigen is compiled for AVX-512; it is not in eadreg's code.
  set(EADREG_PROGRAM_FLAGS -march=native -Wno-maybe-uninitialized -Wno-uninitialized)
endif()
set(EADREG_PYTHON /usr/bin/python3 CACHE FILEPATH "Python with numpy, torch, open3d and sklearn (Debian's)")

# Programs first, so that tests can run them.
if(EADREG_BUILD_EXAMPLES)
  add_subdirectory(examples)
  add_subdirectory(tools)
endif()
if(EADREG_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(EADREG_BUILD_PYTHON)
  add_subdirectory(python)
endif()
if(EADREG_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

# `cpack -G DEB` in a build configured with CMAKE_INSTALL_PREFIX=/usr
# (scripts/package.sh): headers, CMake config, the CLI and eadreg-sim, the
# models and the Python module in one package (docs/install.md).
if(EADREG_TOP_LEVEL)
  set(CPACK_PACKAGE_NAME eadreg)
  set(CPACK_PACKAGE_VENDOR "eadreg")
  set(CPACK_PACKAGE_CONTACT "eadreg maintainers <eadreg@localhost>")
  set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "LiDAR point cloud registration: header-only C++17 library, CLI and Python module")
  set(CPACK_RESOURCE_FILE_LICENSE ${CMAKE_CURRENT_SOURCE_DIR}/LICENSE)
  set(CPACK_PACKAGING_INSTALL_PREFIX ${CMAKE_INSTALL_PREFIX})
  set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
  # The libraries the programs link (libpng, libgomp, libc) come from
  # dpkg-shlibdeps; the headers need Eigen and nanoflann at build time.
  set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
  set(CPACK_DEBIAN_PACKAGE_DEPENDS "libeigen3-dev (>= 3.3), libnanoflann-dev")
  if(EADREG_BUILD_PYTHON)
    # The module is built for one Python minor version (its ABI tag).
    execute_process(COMMAND ${EADREG_PYTHON} -c
      "import sys; v = sys.version_info; print(f'python3 (>= {v[0]}.{v[1]}), python3 (<< {v[0]}.{v[1] + 1})')"
      OUTPUT_VARIABLE EADREG_DEB_PYTHON OUTPUT_STRIP_TRAILING_WHITESPACE)
    string(APPEND CPACK_DEBIAN_PACKAGE_DEPENDS ", ${EADREG_DEB_PYTHON}")
  endif()
  set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "python3-numpy")
  set(CPACK_DEBIAN_PACKAGE_SECTION science)
  include(CPack)
endif()
