// dolsim.v1.AnalysisService: the calls as plain functions over the experiment store
// (dolsim_analysis: no gRPC server, no ODE); the gRPC class over them is analysis_grpc.h. The
// statistics are engine/stats/ (efficiency_model.h, statistical_tests.h) and
// dolsim/foraging/division_of_labour.h; this layer selects the SUCCEEDED runs, builds the
// samples (paired by instance where a test is paired), and converts to and from the protos.
// Errors: InvalidArgument naming the field, its value and what is allowed; NotFound for an
// unknown experiment; FailedPrecondition for no finished runs, a SANET experiment, or data that a
// fit or test cannot use (the engine's reason in the message).
#pragma once

#include "absl/status/statusor.h"
#include "dolsim/storage/reader_pool.h"
#include "dolsim/v1/analysis_service.pb.h"

namespace dolsim::analysis_service {

// Sec. 4.8.4: Eq. 4.5 fitted per policy over its runs' (D, G, nu); Eq. 4.6 for two policies.
absl::StatusOr<dolsim::v1::EfficiencyModel> FitEfficiencyModel(
    storage::ReaderPool& readers, const dolsim::v1::FitEfficiencyModelRequest& request);

// The thesis's tests on groups of runs (footnotes of Sec. 4.8-4.11, 5.6), Bonferroni-corrected
// over the call when several are asked.
absl::StatusOr<dolsim::v1::GroupComparisons> CompareGroups(
    storage::ReaderPool& readers, const dolsim::v1::CompareGroupsRequest& request);

// Figs. 4.15 / 4.16 (class proportions), 5.11 (most-active share), 5.8 (final T_l bins) and
// Table 4.6 (forager counts of heterogeneous groups, with its chi-squared and ANOVA).
absl::StatusOr<dolsim::v1::DivisionOfLabour> GetDivisionOfLabour(
    storage::ReaderPool& readers, const dolsim::v1::GetDivisionOfLabourRequest& request);

}  // namespace dolsim::analysis_service
