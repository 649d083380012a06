// Following an experiment to its end, shared by `dolsim watch` and `dolsim submit --watch`.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include <grpcpp/channel.h>

namespace dolsim::cli {

// Streams WatchExperiment: a progress bar with ETA on stderr (plain lines when it is not a
// terminal), then the final state on stdout. Each stream has a deadline and is reopened when it
// expires. 0 if the experiment SUCCEEDED, 1 if it FAILED or was CANCELLED; errors as
// ReportRpcError.
int WatchExperiment(const char* command, const std::string& server,
                    const std::shared_ptr<grpc::Channel>& channel, int64_t id);

}  // namespace dolsim::cli
