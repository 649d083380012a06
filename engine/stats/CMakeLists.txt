# dolsim_stats: the statistical tests of the thesis (statistical_tests.h), the efficiency model
# (efficiency_model.h) and the pairing of samples by instance (samples.h). Eigen and Boost.Math
# only (private; the headers include neither): no ODE, nothing of the simulations.
file(GLOB DOLSIM_STATS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(dolsim_stats STATIC ${DOLSIM_STATS_SOURCES})
target_include_directories(dolsim_stats PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_stats PUBLIC dolsim_core
                                   PRIVATE Eigen3::Eigen Boost::headers dolsim_warnings)
