# The fuzzers' CI smoke: one ctest test per target (label fuzz), each scripts/fuzz.sh TARGET
# --time 60 --no-build on the clang build in ${PROJECT_BINARY_DIR}-fuzz, which scripts/test.sh
# builds before ctest runs (scripts/fuzz.sh --build-only). Registered only where clang++-14 is.
find_program(DOLSIM_CLANGXX_14 clang++-14)
option(DOLSIM_FUZZ_SMOKE "Register the fuzzers' 60 s smoke tests (label fuzz)" ON)
if(DOLSIM_FUZZ_SMOKE AND DOLSIM_CLANGXX_14)
  foreach(target spec rest page_token engine)
    add_test(NAME Fuzz.${target}
             COMMAND ${PROJECT_SOURCE_DIR}/scripts/fuzz.sh ${target} --time 60 --no-build
                     --build-dir ${PROJECT_BINARY_DIR}-fuzz)
    set_tests_properties(Fuzz.${target} PROPERTIES LABELS fuzz TIMEOUT 400)
  endforeach()
endif()
