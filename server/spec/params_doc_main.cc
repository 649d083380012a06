// dolsim-params-doc OUT: writes ParameterReference() (docs/parameters.md) to OUT.
#include <cstdio>
#include <fstream>

#include "dolsim/spec/params.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUT.md\n", argv[0]);
    return 2;
  }
  std::ofstream out(argv[1], std::ios::binary | std::ios::trunc);
  out << dolsim::spec::ParameterReference();
  out.close();
  if (!out) {
    std::fprintf(stderr, "%s: cannot write %s\n", argv[0], argv[1]);
    return 1;
  }
  return 0;
}
