# dolsim_slurm_executor: submits, tracks and cancels Slurm array jobs whose tasks run
# `dolsim worker` against dolsimd (issue 12; docs/cluster.md). No gRPC, protobuf or SQLite: it
# sees the queue through a demand callback and Slurm through its commands (argv, never a shell).
add_library(dolsim_slurm_executor STATIC command.cc shell_words.cc slurm_executor.cc)
target_include_directories(dolsim_slurm_executor PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_slurm_executor PUBLIC absl::status absl::statusor
                      PRIVATE absl::strings spdlog::spdlog dolsim_common dolsim_warnings Threads::Threads)
