// Following an experiment to its end, shared by `dolsim watch` and `dolsim submit --watch`.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <grpcpp/channel.h>

#include "dolsim/v1/service.pb.h"

namespace dolsim::cli {

// Streams WatchExperiment: a progress bar with ETA on stderr (plain lines when it is not a
// terminal), then the final state on stdout. Each stream has a deadline and is reopened when it
// expires. 0 if the experiment SUCCEEDED, 1 if it FAILED or was CANCELLED; errors as
// ReportRpcError.
int WatchExperiment(const char* command, const std::string& server,
                    const std::shared_ptr<grpc::Channel>& channel, int64_t id);

// Follows several experiments with ONE progress bar (`dolsim reproduce`): polls GetExperiment
// every `period_s`, weighting each experiment's progress by weights[i] (its estimated cost), with
// the ETA extrapolated from the elapsed time since the call. Returns when every experiment is
// terminal: 0 if all SUCCEEDED, 1 otherwise (each failed one named on stderr); errors as
// ReportRpcError. `last` receives the final state of each experiment.
int WatchExperiments(const char* command, const std::string& server,
                     const std::shared_ptr<grpc::Channel>& channel, const std::vector<int64_t>& ids,
                     const std::vector<double>& weights, std::vector<dolsim::v1::Experiment>* last,
                     double period_s = 1.0);

}  // namespace dolsim::cli
