# The fuzzers' CI smoke: one ctest test per target (label fuzz), each scripts/fuzz.sh TARGET
# --runs N -- -seed=1 --no-build on the clang build in ${PROJECT_BINARY_DIR}-fuzz, which
# scripts/test.sh builds before ctest runs (scripts/fuzz.sh --build-only). Registered only where
# clang++-14 is.
#
# A fixed seed and a fixed number of executions, not a time budget: the smoke does the same amount
# of work whatever the machine's load (a 60 s budget ran 4 658 engine inputs in one CI run). It is
# not bit-for-bit the same walk on every run: coverage feedback depends on addresses (ASLR), so two
# clean runs of the engine target with -seed=1 kept 762 and 801 inputs. Finding new inputs is the
# long campaigns' job (scripts/fuzz.sh TARGET --time S, fuzz/README.md). The engine's 6 000 took
# 33 s of CPU on the loaded development machine.
find_program(DOLSIM_CLANGXX_14 clang++-14)
option(DOLSIM_FUZZ_SMOKE "Register the fuzzers' smoke tests (label fuzz)" ON)
if(DOLSIM_FUZZ_SMOKE AND DOLSIM_CLANGXX_14)
  set(_dolsim_fuzz_runs_spec 600000)
  set(_dolsim_fuzz_runs_rest 500000)
  set(_dolsim_fuzz_runs_page_token 400000)
  set(_dolsim_fuzz_runs_engine 6000)
  foreach(target spec rest page_token engine)
    add_test(NAME Fuzz.${target}
             COMMAND ${PROJECT_SOURCE_DIR}/scripts/fuzz.sh ${target} --runs ${_dolsim_fuzz_runs_${target}}
                     --no-build --build-dir ${PROJECT_BINARY_DIR}-fuzz -- -seed=1)
    set_tests_properties(Fuzz.${target} PROPERTIES LABELS fuzz TIMEOUT 600)
  endforeach()
endif()
