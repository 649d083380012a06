# Compile flags of the fuzz build (DOLSIM_FUZZ=ON): every target of it (our libraries and the
# generated protobuf code) gets libFuzzer's coverage instrumentation, ASan and UBSan. System
# libraries (protobuf, gRPC, Abseil, ODE; built by Debian with gcc and libstdc++) are linked as
# they are: clang with libstdc++ links against them, and they are not instrumented.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "DOLSIM_FUZZ needs clang (scripts/fuzz.sh configures clang++-14); "
                      "this is ${CMAKE_CXX_COMPILER_ID}")
endif()
# Asserts stay on (the REQUIRES of our code are checked), and so do libstdc++'s bounds checks.
add_compile_options(-O1 -g -fno-omit-frame-pointer -U NDEBUG -D_GLIBCXX_ASSERTIONS
                    -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined)
add_link_options(-fsanitize=address,undefined)

# dolsim_fuzz_engine_coverage(): the engine's libraries keep libFuzzer's edge coverage but not its
# comparison tracing (-fsanitize-coverage=trace-cmp, part of fuzzer-no-link). The engine's hot
# loops compare doubles and indices millions of times an input, and tracing each comparison took
# 42 % of fuzz_engine's CPU, with libFuzzer's per-feature bookkeeping another 11 % (perf, 20 s of a
# long run); the values those comparisons see are physics, not input bytes that a traced operand
# could help the mutator match. The input-driven comparisons (the JSON parser, validation, the
# cost check, the adapters in server/spec) stay traced.
function(dolsim_fuzz_engine_coverage)
  foreach(dir core ode stats foraging sanet)
    get_property(targets DIRECTORY ${PROJECT_SOURCE_DIR}/engine/${dir} PROPERTY BUILDSYSTEM_TARGETS)
    foreach(t IN LISTS targets)
      get_target_property(type ${t} TYPE)
      if(type MATCHES "STATIC_LIBRARY|OBJECT_LIBRARY|SHARED_LIBRARY")
        target_compile_options(${t} PRIVATE -fno-sanitize-coverage=trace-cmp)
      endif()
    endforeach()
  endforeach()
endfunction()
