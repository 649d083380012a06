// A run's output on the wire (issue 12): runner::ExecutedRun <-> the chunks of
// WorkerService.Complete (proto/dolsim/v1/worker.proto), and a leased run back to its stored row.
// Doubles travel as IEEE-754 bits (protobuf `double`), so what a remote worker computed is stored
// bit for bit as a worker thread's output would be.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "dolsim/runner/execute_run.h"
#include "dolsim/storage/rows.h"
#include "dolsim/v1/worker.pb.h"

namespace dolsim::workers {

// Trace rows per chunk, so that a chunk stays well below dolsimd's 1 MiB message limit
// (--max-request-bytes): 8 192 task snapshots, the widest rows (7 doubles, 2 ints), are ~480 kB.
inline constexpr size_t kRowsPerChunk = 8192;
// At most this many rows per trace in one Complete (the header's counts are checked first).
inline constexpr int64_t kMaxTraceRows = 100'000'000;

// Calls write(chunk) for the header and then the trace chunks of `run`; stops and returns false
// when a write fails.
bool WriteCompleteChunks(const std::string& lease_id, const runner::ExecutedRun& run,
                         const std::function<bool(const dolsim::v1::CompleteChunk&)>& write,
                         size_t rows_per_chunk = kRowsPerChunk);

// Reassembles the chunks of one Complete. InvalidArgument (naming what is wrong) for a stream that
// does not start with a header, a chunk whose columns differ in length, more rows than the header
// announced or beyond kMaxTraceRows, an unknown robot class or a trace of the other kind.
class CompleteAssembler {
 public:
  absl::Status Add(const dolsim::v1::CompleteChunk& chunk);
  // The output once every announced row arrived (InvalidArgument otherwise).
  absl::StatusOr<runner::ExecutedRun> Finish();
  const std::string& lease_id() const { return lease_id_; }

 private:
  bool have_header_ = false;
  std::string lease_id_;
  dolsim::v1::CompleteHeader header_;
  runner::ExecutedRun run_;
};

// The stored row of a leased run (factors, seeds, run_index, ids): what RunPlanFromRow reads.
storage::RunRow RowOfLeasedRun(const dolsim::v1::LeasedRun& leased);
// The other way, for the coordinator.
void FillLeasedRun(const storage::RunRow& row, dolsim::v1::LeasedRun* out);

}  // namespace dolsim::workers
