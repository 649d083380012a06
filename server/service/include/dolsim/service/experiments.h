// The calls of dolsim.v1.ExperimentService as plain functions (the gRPC class in
// grpc_services.h only maps their absl::Status to grpc::Status). Errors: InvalidArgument naming
// the field, NotFound for unknown ids, AlreadyExists for a request_id reused with another spec,
// ResourceExhausted for a full queue, Unavailable while shutting down.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "dolsim/service/auth.h"
#include "dolsim/service/job_manager.h"
#include "dolsim/v1/service.pb.h"

namespace dolsim::service {

inline constexpr int kDefaultExperimentsPageSize = 50;
inline constexpr int kMaxExperimentsPageSize = 1000;
inline constexpr int kDefaultRunsPageSize = 100;
inline constexpr int kMaxRunsPageSize = 10000;

// `client`: the quota key (JobManager::Submit), Caller::client_key over gRPC; `owner`: the
// authenticated principal ("" in open mode), stored with the experiment.
absl::StatusOr<dolsim::v1::Experiment> SubmitExperiment(
    JobManager& jobs, const dolsim::v1::SubmitExperimentRequest& request,
    const std::string& client = "", const std::string& owner = "");

// The key of a gRPC caller's queue quota: "peer:<host>" from ServerContext::peer()
// ("ipv4:127.0.0.1:53122" -> "peer:127.0.0.1", "ipv6:[::1]:4" -> "peer:[::1]", a Unix socket ->
// "peer:unix"). The port is dropped, so that a client cannot get a fresh quota by reconnecting.
// With authentication the key is "principal:<name>" instead (auth.h, Caller::client_key).
std::string ClientKeyFromPeer(std::string_view peer);
absl::StatusOr<dolsim::v1::Experiment> GetExperiment(
    JobManager& jobs, const dolsim::v1::GetExperimentRequest& request);
absl::StatusOr<dolsim::v1::ListExperimentsResponse> ListExperiments(
    JobManager& jobs, const dolsim::v1::ListExperimentsRequest& request);
// With a caller: PERMISSION_DENIED unless it may cancel the experiment (its owner, or an admin;
// Caller::MayCancel). Null: no check (open mode).
absl::StatusOr<dolsim::v1::Experiment> CancelExperiment(
    JobManager& jobs, const dolsim::v1::CancelExperimentRequest& request,
    const Caller* caller = nullptr);
absl::StatusOr<dolsim::v1::ListRunsResponse> ListRuns(JobManager& jobs,
                                                      const dolsim::v1::ListRunsRequest& request);

// One WatchExperiment event: the experiment as it is now and its ETA. NotFound, InvalidArgument.
absl::StatusOr<dolsim::v1::ExperimentEvent> ExperimentEventNow(JobManager& jobs,
                                                               int64_t experiment_id);

}  // namespace dolsim::service
