// AnalysisServiceImpl: each handler runs the plain function, logs one line, maps the status.
#include "dolsim/analysis_service/analysis_grpc.h"
#include "dolsim/service/grpc_services.h"

namespace dolsim::analysis_service {
using service::RespondAs;

grpc::Status AnalysisServiceImpl::FitEfficiencyModel(
    grpc::ServerContext* context, const dolsim::v1::FitEfficiencyModelRequest* request,
    dolsim::v1::EfficiencyModel* response) {
  return RespondAs("FitEfficiencyModel", auth_, auth::Role::kReader, context, response,
                   [&](const service::Caller&) {
    return analysis_service::FitEfficiencyModel(readers_, *request);
  });
}

grpc::Status AnalysisServiceImpl::CompareGroups(grpc::ServerContext* context,
                                                const dolsim::v1::CompareGroupsRequest* request,
                                                dolsim::v1::GroupComparisons* response) {
  return RespondAs("CompareGroups", auth_, auth::Role::kReader, context, response,
                   [&](const service::Caller&) { return analysis_service::CompareGroups(readers_, *request); });
}

grpc::Status AnalysisServiceImpl::GetDivisionOfLabour(
    grpc::ServerContext* context, const dolsim::v1::GetDivisionOfLabourRequest* request,
    dolsim::v1::DivisionOfLabour* response) {
  return RespondAs("GetDivisionOfLabour", auth_, auth::Role::kReader, context, response,
                   [&](const service::Caller&) {
    return analysis_service::GetDivisionOfLabour(readers_, *request);
  });
}

}  // namespace dolsim::analysis_service
