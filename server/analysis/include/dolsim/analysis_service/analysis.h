// dolsim.v1.AnalysisService: the calls as plain functions over the experiment store, and the
// gRPC class over them. The statistics are engine/stats/ (efficiency_model.h,
// statistical_tests.h, division_of_labour.h); this layer selects the SUCCEEDED runs, builds the
// samples (paired by instance where a test is paired), and converts to and from the protos.
// Errors: InvalidArgument naming the field, its value and what is allowed; NotFound for an
// unknown experiment; FailedPrecondition for no finished runs, a SANET experiment, or data that a
// fit or test cannot use (the engine's reason in the message).
#pragma once

#include "absl/status/statusor.h"
#include "dolsim/service/auth.h"
#include "dolsim/service/reader_pool.h"
#include "dolsim/v1/analysis_service.grpc.pb.h"

namespace dolsim::analysis_service {

// Sec. 4.8.4: Eq. 4.5 fitted per policy over its runs' (D, G, nu); Eq. 4.6 for two policies.
absl::StatusOr<dolsim::v1::EfficiencyModel> FitEfficiencyModel(
    service::ReaderPool& readers, const dolsim::v1::FitEfficiencyModelRequest& request);

// The thesis's tests on groups of runs (footnotes of Sec. 4.8-4.11, 5.6), Bonferroni-corrected
// over the call when several are asked.
absl::StatusOr<dolsim::v1::GroupComparisons> CompareGroups(
    service::ReaderPool& readers, const dolsim::v1::CompareGroupsRequest& request);

// Figs. 4.15 / 4.16 (class proportions), 5.11 (most-active share), 5.8 (final T_l bins) and
// Table 4.6 (forager counts of heterogeneous groups, with its chi-squared and ANOVA).
absl::StatusOr<dolsim::v1::DivisionOfLabour> GetDivisionOfLabour(
    service::ReaderPool& readers, const dolsim::v1::GetDivisionOfLabourRequest& request);

// The gRPC service: one synchronous handler per call, each logging one line like dolsimd's other
// services (event=request method=... status=... duration_ms=...).
class AnalysisServiceImpl final : public dolsim::v1::AnalysisService::Service {
 public:
  // readers (and auth, when given; null: open mode) must outlive this service. Every method
  // needs the reader role (service/auth.h).
  explicit AnalysisServiceImpl(service::ReaderPool& readers,
                               const service::Authenticator* auth = nullptr)
      : readers_(readers), auth_(auth) {}

  grpc::Status FitEfficiencyModel(grpc::ServerContext* context,
                                  const dolsim::v1::FitEfficiencyModelRequest* request,
                                  dolsim::v1::EfficiencyModel* response) override;
  grpc::Status CompareGroups(grpc::ServerContext* context,
                             const dolsim::v1::CompareGroupsRequest* request,
                             dolsim::v1::GroupComparisons* response) override;
  grpc::Status GetDivisionOfLabour(grpc::ServerContext* context,
                                   const dolsim::v1::GetDivisionOfLabourRequest* request,
                                   dolsim::v1::DivisionOfLabour* response) override;

 private:
  service::ReaderPool& readers_;
  const service::Authenticator* auth_;
};

}  // namespace dolsim::analysis_service
