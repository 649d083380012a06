// The gRPC class of dolsim.v1.AnalysisService over the plain functions of analysis.h
// (dolsim_analysis_service; it links dolsim_service for authentication and RespondAs).
#pragma once

#include "dolsim/analysis_service/analysis.h"
#include "dolsim/service/auth.h"
#include "dolsim/storage/reader_pool.h"
#include "dolsim/v1/analysis_service.grpc.pb.h"

namespace dolsim::analysis_service {

// The gRPC service: one synchronous handler per call, each logging one line like dolsimd's other
// services (event=request method=... status=... duration_ms=...).
class AnalysisServiceImpl final : public dolsim::v1::AnalysisService::Service {
 public:
  // readers (and auth, when given; null: open mode) must outlive this service. Every method
  // needs the reader role (service/auth.h).
  explicit AnalysisServiceImpl(storage::ReaderPool& readers,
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
  storage::ReaderPool& readers_;
  const service::Authenticator* auth_;
};

}  // namespace dolsim::analysis_service
