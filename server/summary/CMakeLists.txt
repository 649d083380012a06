# dolsim_summary: the text of an experiment's summary (SummaryToJson). The summary itself is the
# kind's (tasks::SummarizeExperiment, server/tasks/<kind>/<kind>_summary.cc).
add_library(dolsim_summary STATIC experiment_summary.cc)
target_include_directories(dolsim_summary PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_summary PUBLIC dolsim_proto PRIVATE dolsim_warnings)
