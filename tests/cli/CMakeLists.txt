# CLI tests: test_cli.sh runs the built eadreg binary (exit codes, messages,
# eval --json schema, register --json, view PNG/SVG) on small simulated
# scans with the fixture model written by write_fixture_model.
add_executable(write_fixture_model write_fixture_model.cpp)
target_link_libraries(write_fixture_model PRIVATE eadreg::eadreg)
target_compile_options(write_fixture_model PRIVATE ${EADREG_WARNINGS})

# tools/ is added after tests/, so the targets are named by generator
# expressions (resolved at generate time) rather than tested with if(TARGET).
set(EADREG_CLI_TEST_SIM "")
if(EXISTS ${PROJECT_SOURCE_DIR}/tools/sim/CMakeLists.txt)
  set(EADREG_CLI_TEST_SIM $<TARGET_FILE:eadreg-sim>)
endif()
add_test(NAME cli
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/test_cli.sh $<TARGET_FILE:eadreg_cli>
                 $<TARGET_FILE:write_fixture_model> ${EADREG_PYTHON} ${EADREG_CLI_TEST_SIM})
# About 20 s on a loaded 2-core machine; the generous limit is for a busier one.
set_tests_properties(cli PROPERTIES TIMEOUT 600)
