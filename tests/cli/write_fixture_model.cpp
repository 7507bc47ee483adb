// write_fixture_model OUT.eadw: writes the test fixture weights
// (tests/fixture_model.hpp) as a model file for the CLI tests.
#include <cstdio>
#include <exception>

#include "../fixture_model.hpp"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: write_fixture_model OUT.eadw\n");
    return 2;
  }
  try {
    eadreg_test::fixture_weights().save(argv[1]);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "write_fixture_model: %s\n", e.what());
    return 1;
  }
  return 0;
}
