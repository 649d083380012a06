#include "experiment_format.h"

#include <cstdio>
#include <ctime>

#include "absl/strings/str_format.h"

namespace dolsim::cli {

bool IsTerminal(dolsim::v1::JobState state) {
  return state == dolsim::v1::SUCCEEDED || state == dolsim::v1::FAILED ||
         state == dolsim::v1::CANCELLED;
}

int RunsDone(const dolsim::v1::Experiment& e) {
  return e.runs_succeeded() + e.runs_failed() + e.runs_cancelled();
}

double ShownProgress(const dolsim::v1::Experiment& e) {
  if (e.state() != dolsim::v1::CANCELLED) return e.progress();
  return e.runs_total() > 0
             ? static_cast<double>(e.runs_succeeded() + e.runs_failed()) / e.runs_total()
             : 0.0;
}

std::string RunsText(const dolsim::v1::Experiment& e) {
  if (e.state() == dolsim::v1::CANCELLED) {
    return absl::StrFormat("cancelled after %d of %d runs", e.runs_succeeded() + e.runs_failed(),
                           e.runs_total());
  }
  return absl::StrFormat("%d/%d runs", RunsDone(e), e.runs_total());
}

std::string QueueText(const dolsim::v1::Experiment& e) {
  if (!e.has_queue_position()) return "";
  if (e.queue_position() == 0) return "next in the queue";
  return absl::StrFormat("%d run%s ahead in the queue", e.queue_position(),
                         e.queue_position() == 1 ? "" : "s");
}

std::string FormatTimestamp(int64_t unix_ms) {
  if (unix_ms == 0) return "-";
  const std::time_t t = static_cast<std::time_t>(unix_ms / 1000);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M:%SZ", &tm);
  return buf;
}

std::string PlacementText(const dolsim::v1::Placement& p) {
  if (p.kind().empty()) return "";
  std::string out = absl::StrFormat("%s %s:%d", p.kind() == "THREAD" ? "thread" : "worker",
                                    p.host(), p.pid());
  if (!p.slurm_array_job_id().empty()) {
    out += absl::StrFormat(" slurm %s_%s", p.slurm_array_job_id(), p.slurm_array_task_id());
    if (!p.slurm_job_id().empty() && p.slurm_job_id() != p.slurm_array_job_id()) {
      out += absl::StrFormat(" (job %s)", p.slurm_job_id());
    }
  } else if (!p.slurm_job_id().empty()) {
    out += absl::StrFormat(" slurm %s", p.slurm_job_id());
  }
  return out;
}

void PrintExperimentStatus(const dolsim::v1::Experiment& e) {
  const int queued = e.runs_total() - RunsDone(e) - e.runs_running();
  std::printf("experiment %lld \"%s\"\n", static_cast<long long>(e.id()), e.name().c_str());
  std::printf("  state      %s\n", dolsim::v1::JobState_Name(e.state()).c_str());
  if (e.state() == dolsim::v1::CANCELLED) {
    std::printf("  progress   %s (%.1f%%)\n", RunsText(e).c_str(), 100 * ShownProgress(e));
  } else {
    std::printf("  progress   %.1f%%\n", 100 * e.progress());
  }
  std::printf("  runs       %d total: %d succeeded, %d failed, %d cancelled, %d running, "
              "%d queued\n",
              e.runs_total(), e.runs_succeeded(), e.runs_failed(), e.runs_cancelled(),
              e.runs_running(), queued);
  if (e.has_queue_position()) std::printf("  queue      %s\n", QueueText(e).c_str());
  if (!e.request_id().empty()) std::printf("  request_id %s\n", e.request_id().c_str());
  if (!e.owner().empty()) std::printf("  owner      %s\n", e.owner().c_str());
  std::printf("  created    %s\n", FormatTimestamp(e.created_at_ms()).c_str());
  std::printf("  finished   %s\n", FormatTimestamp(e.finished_at_ms()).c_str());
  for (const dolsim::v1::PlacementCount& c : e.running_on()) {
    std::printf("  running on %s: %d run%s\n", PlacementText(c.placement()).c_str(), c.runs(),
                c.runs() == 1 ? "" : "s");
  }
}

std::string ExperimentLine(const dolsim::v1::Experiment& e) {
  return absl::StrFormat(
      "experiment %d \"%s\": %s, %s (%d succeeded, %d failed, %d cancelled)", e.id(), e.name(),
      dolsim::v1::JobState_Name(e.state()), RunsText(e), e.runs_succeeded(), e.runs_failed(),
      e.runs_cancelled());
}

}  // namespace dolsim::cli
