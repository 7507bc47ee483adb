# The `eadreg` Python module (pybind11), built for EADREG_PYTHON (Debian's
# /usr/bin/python3 by default). Importable from the build tree with
# PYTHONPATH=<build>/python; installed into EADREG_PYTHON_INSTALL_DIR.
# docs/python.md.
set(Python_EXECUTABLE ${EADREG_PYTHON} CACHE FILEPATH "Python the eadreg module is built for" FORCE)
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(FATAL_ERROR "EADREG_BUILD_PYTHON needs pybind11 (Debian: pybind11-dev python3-dev, "
                      "installed by scripts/install-deps.sh); or configure with -DEADREG_BUILD_PYTHON=OFF")
endif()

# NO_EXTRAS: no LTO (the CLI has none; its float sums then round alike) and no strip.
pybind11_add_module(eadreg_python NO_EXTRAS eadreg_module.cpp)
set_target_properties(eadreg_python PROPERTIES OUTPUT_NAME eadreg LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(eadreg_python PRIVATE eadreg::eadreg)
# The same flags as the CLI, so that a registration costs what it costs there.
target_compile_options(eadreg_python PRIVATE ${EADREG_WARNINGS} ${EADREG_PROGRAM_FLAGS})
target_compile_definitions(eadreg_python PRIVATE EIGEN_DONT_PARALLELIZE EADREG_VERSION="${PROJECT_VERSION}")
find_package(OpenMP)
if(OpenMP_CXX_FOUND)
  target_link_libraries(eadreg_python PRIVATE OpenMP::OpenMP_CXX)  # threads > 1
endif()

# Relative to the install prefix: <prefix>/lib/python3.X/dist-packages on
# Debian (on its sys.path for /usr/local and /usr), site-packages elsewhere.
execute_process(
  COMMAND ${Python_EXECUTABLE} -c
    "import os, sysconfig; p = os.path.relpath(sysconfig.get_path('platlib', 'posix_prefix', vars={'platbase': '/p', 'base': '/p'}), '/p'); print(p.replace('site-packages', 'dist-packages') if 'deb_system' in sysconfig.get_scheme_names() else p)"
  OUTPUT_VARIABLE EADREG_PYTHON_DEFAULT_INSTALL_DIR OUTPUT_STRIP_TRAILING_WHITESPACE)
set(EADREG_PYTHON_INSTALL_DIR ${EADREG_PYTHON_DEFAULT_INSTALL_DIR} CACHE STRING
    "Where `install` puts the eadreg Python module (relative to CMAKE_INSTALL_PREFIX, or absolute)")
# OPTIONAL: an install of the headers alone (scripts/test-consumers.sh installs
# without building) skips the module instead of failing.
install(TARGETS eadreg_python LIBRARY DESTINATION ${EADREG_PYTHON_INSTALL_DIR} OPTIONAL)
# eadreg_dask (pairs on a Dask cluster, docs/dask.md) lies next to the module, in the build tree too.
configure_file(eadreg_dask.py ${CMAKE_CURRENT_BINARY_DIR}/eadreg_dask.py COPYONLY)
install(FILES eadreg_dask.py DESTINATION ${EADREG_PYTHON_INSTALL_DIR} OPTIONAL)

# Tests (python/tests/test_bindings.py): a simulated HDL-64E pair and a
# 100-frame VLP-16 sequence from eadreg-sim; the C++ answers from the CLI's
# `register --json` and `odometry`, and from register_frames_cpp (below); both
# programs are built only with EADREG_BUILD_EXAMPLES (tools/ is added before python/).
if(EADREG_BUILD_TESTS AND TARGET eadreg_cli AND TARGET eadreg-sim)
  set(data ${CMAKE_CURRENT_BINARY_DIR}/test_data)
  set(sequence ${CMAKE_CURRENT_BINARY_DIR}/test_sequence)
  add_test(NAME python_sim_pair
           COMMAND $<TARGET_FILE:eadreg-sim> --seed 5 --style suburban --sensor hdl64e --frames 11 --out ${data} --quiet)
  set_tests_properties(python_sim_pair PROPERTIES FIXTURES_SETUP eadreg_python_data TIMEOUT 120)
  add_test(NAME python_sim_sequence
           COMMAND $<TARGET_FILE:eadreg-sim> --seed 3 --style suburban --sensor vlp16 --frames 100 --out ${sequence} --quiet)
  set_tests_properties(python_sim_sequence PROPERTIES FIXTURES_SETUP eadreg_python_sequence TIMEOUT 300)

  # register_frames with and without a guess in C++, for the frames group.
  add_executable(eadreg_register_frames_cpp tests/register_frames_cpp.cpp)
  target_link_libraries(eadreg_register_frames_cpp PRIVATE eadreg::eadreg)
  target_compile_options(eadreg_register_frames_cpp PRIVATE ${EADREG_WARNINGS} ${EADREG_PROGRAM_FLAGS})
  target_compile_definitions(eadreg_register_frames_cpp PRIVATE EIGEN_DONT_PARALLELIZE)

  foreach(group matches_cpp bad_inputs threads api frames odometry dask)
    add_test(NAME python_${group}
             COMMAND ${Python_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_bindings.py ${group}
                     --data ${data} --sequence ${sequence} --cli $<TARGET_FILE:eadreg_cli>
                     --frames-cpp $<TARGET_FILE:eadreg_register_frames_cpp> --model ${PROJECT_SOURCE_DIR}/models/eadreg.eadw)
    set_tests_properties(python_${group} PROPERTIES
      FIXTURES_REQUIRED eadreg_python_data TIMEOUT 300
      ENVIRONMENT "PYTHONPATH=$<TARGET_FILE_DIR:eadreg_python>")
  endforeach()
  set_tests_properties(python_odometry python_dask PROPERTIES FIXTURES_REQUIRED "eadreg_python_data;eadreg_python_sequence")
endif()

# The C++ side of python/tests/time_align.py, built only on request
# (cmake --build B --target eadreg_time_align_cpp), with the module's flags.
add_executable(eadreg_time_align_cpp EXCLUDE_FROM_ALL tests/time_align_cpp.cpp)
target_link_libraries(eadreg_time_align_cpp PRIVATE eadreg::eadreg)
target_compile_options(eadreg_time_align_cpp PRIVATE ${EADREG_WARNINGS} ${EADREG_PROGRAM_FLAGS})
target_compile_definitions(eadreg_time_align_cpp PRIVATE EIGEN_DONT_PARALLELIZE)
if(OpenMP_CXX_FOUND)
  target_link_libraries(eadreg_time_align_cpp PRIVATE OpenMP::OpenMP_CXX)
endif()
