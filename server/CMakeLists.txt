# auth/     bearer tokens (the --auth-tokens file, hashes, roles) and TLS files (OpenSSL)
# spec/     spec loading, validation, expansion into runs (each kind's part in tasks/<kind>/), adapters
# summary/  the text (JSON) of an experiment's summary; the summary itself is its kind's (tasks/)
# runner/   executes runs (execute_run.h, shared by `dolsim sim` and dolsimd); the local runner
# service/  dolsimd's job manager (durable queue, writer, workers) and gRPC services
# export/   an experiment's export files (run metrics, traces), as a directory or a zip/tar
# rest/     the REST/JSON gateway in front of the gRPC services (dolsimd)
# executors/ where runs execute besides the worker threads: slurm/ (sbatch --array of `dolsim worker`)
# dolsimd/  the server binary (after rest/: it links dolsim_rest when that target exists)
# spdlog (dolsim_service, dolsimd): GLOBAL so that targets linking dolsim_service elsewhere (tests)
# resolve it too.
if(NOT TARGET spdlog::spdlog)
  find_package(spdlog CONFIG REQUIRED GLOBAL)
endif()

foreach(dir auth spec summary tasks runner service workers analysis export rest executors dolsimd)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
