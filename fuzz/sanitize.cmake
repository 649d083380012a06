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
