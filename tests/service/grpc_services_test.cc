// Tests server/service/grpc_services.cc through a real gRPC server on a loopback port: status
// mapping, the WatchExperiment stream (events until the terminal state, at least once a second,
// cancellation by the client, end at shutdown), and the streamed GetPlTrace and ExportTrace.
#include "dolsim/service/grpc_services.h"

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <filesystem>

#include <chrono>
#include <thread>

#include "tests/service/service_test_util.h"

namespace dolsim::service {
namespace {

using storage::RunState;
using testing::SmallSpec;
using testing::TempDbPath;
using testing::WaitFor;
using testing::WaitForEnd;
using Clock = std::chrono::steady_clock;

class GrpcServicesTest : public ::testing::Test {
 protected:
  void SetUp() override { Start(2); }
  void TearDown() override { Stop(); }

  void Start(int workers) {
    JobManagerOptions o;
    o.db_path = path_.path();
    o.workers = workers;
    auto jobs = JobManager::Start(o);
    ASSERT_TRUE(jobs.ok()) << jobs.status();
    jobs_ = *std::move(jobs);
    experiments_ = std::make_unique<ExperimentServiceImpl>(*jobs_);
    traces_ = std::make_unique<TraceServiceImpl>(*jobs_);
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    experiments_->RegisterWith(builder);
    builder.RegisterService(traces_.get());
    server_ = builder.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    experiments_->Start();
    ASSERT_NE(port, 0);
    channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(port),
                                   grpc::InsecureChannelCredentials());
    exp_stub_ = dolsim::v1::ExperimentService::NewStub(channel_);
    trace_stub_ = dolsim::v1::TraceService::NewStub(channel_);
  }
  void Stop() {
    if (server_ == nullptr) return;
    experiments_->Shutdown();
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
    server_->Wait();
    experiments_->Stop();
    server_.reset();
    jobs_->Shutdown();
    experiments_.reset();
    traces_.reset();
    jobs_.reset();
  }

  static void SetDeadline(grpc::ClientContext& ctx, int seconds = 60) {
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(seconds));
  }

  dolsim::v1::Experiment Submit(const dolsim::v1::ExperimentSpec& spec) {
    grpc::ClientContext ctx;
    SetDeadline(ctx);
    dolsim::v1::SubmitExperimentRequest request;
    *request.mutable_spec() = spec;
    dolsim::v1::Experiment e;
    const grpc::Status s = exp_stub_->SubmitExperiment(&ctx, request, &e);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return e;
  }

  TempDbPath path_;
  std::unique_ptr<JobManager> jobs_;
  std::unique_ptr<ExperimentServiceImpl> experiments_;
  std::unique_ptr<TraceServiceImpl> traces_;
  std::unique_ptr<grpc::Server> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<dolsim::v1::ExperimentService::Stub> exp_stub_;
  std::unique_ptr<dolsim::v1::TraceService::Stub> trace_stub_;
};

TEST_F(GrpcServicesTest, ErrorsKeepTheirCodeAndMessage) {
  grpc::ClientContext ctx;
  SetDeadline(ctx);
  dolsim::v1::GetExperimentRequest get;
  get.set_id(4242);
  dolsim::v1::Experiment e;
  grpc::Status s = exp_stub_->GetExperiment(&ctx, get, &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(s.error_message(), "experiment 4242 not found");

  grpc::ClientContext ctx2;
  SetDeadline(ctx2);
  dolsim::v1::SubmitExperimentRequest submit;
  *submit.mutable_spec() = SmallSpec();
  submit.mutable_spec()->mutable_foraging()->add_group_sizes(0);
  s = exp_stub_->SubmitExperiment(&ctx2, submit, &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("foraging.groupSizes[2]"), std::string::npos)
      << s.error_message();

  grpc::ClientContext ctx3;
  SetDeadline(ctx3);
  dolsim::v1::WatchExperimentRequest watch;
  watch.set_id(4242);
  auto reader = exp_stub_->WatchExperiment(&ctx3, watch);
  dolsim::v1::ExperimentEvent event;
  EXPECT_FALSE(reader->Read(&event));
  s = reader->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);

  grpc::ClientContext ctx4;
  SetDeadline(ctx4);
  dolsim::v1::GetPlTraceRequest trace;
  trace.set_run_id(1);
  trace.set_step_s(-5);
  auto chunks = trace_stub_->GetPlTrace(&ctx4, trace);
  dolsim::v1::PlTraceChunk chunk;
  EXPECT_FALSE(chunks->Read(&chunk));
  s = chunks->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);  // no run 1 yet: the id is checked first
}

TEST_F(GrpcServicesTest, WatchStreamsProgressUntilTheExperimentEnds) {
  const dolsim::v1::Experiment submitted = Submit(SmallSpec(3, 2400));  // 12 runs, a few seconds
  grpc::ClientContext ctx;
  SetDeadline(ctx, 120);
  dolsim::v1::WatchExperimentRequest request;
  request.set_id(submitted.id());
  auto reader = exp_stub_->WatchExperiment(&ctx, request);
  std::vector<dolsim::v1::ExperimentEvent> events;
  std::vector<Clock::time_point> times;
  dolsim::v1::ExperimentEvent event;
  while (reader->Read(&event)) {
    events.push_back(event);
    times.push_back(Clock::now());
  }
  const grpc::Status s = reader->Finish();
  ASSERT_TRUE(s.ok()) << s.error_message();
  ASSERT_GE(events.size(), 3u);
  EXPECT_EQ(events.back().experiment().state(), dolsim::v1::SUCCEEDED);
  EXPECT_EQ(events.back().experiment().runs_succeeded(), 12);
  EXPECT_EQ(events.back().experiment().progress(), 1.0);
  EXPECT_EQ(events.back().eta_s(), 0);
  bool saw_running = false, saw_eta = false;
  double max_gap_s = 0, last_progress = 0;
  for (size_t i = 0; i < events.size(); ++i) {
    const auto& e = events[i].experiment();
    saw_running |= e.state() == dolsim::v1::RUNNING;
    saw_eta |= events[i].eta_s() > 0;
    EXPECT_GE(e.progress(), last_progress);
    last_progress = e.progress();
    if (i > 0) {
      max_gap_s =
          std::max(max_gap_s, std::chrono::duration<double>(times[i] - times[i - 1]).count());
    }
    if (i + 1 < events.size()) {
      EXPECT_FALSE(e.state() == dolsim::v1::SUCCEEDED);
    }
  }
  EXPECT_TRUE(saw_running);
  EXPECT_TRUE(saw_eta);
  EXPECT_LT(max_gap_s, 1.0);
  std::printf("watch: %zu events, largest gap %.0f ms\n", events.size(), max_gap_s * 1e3);

  // A watch of a finished experiment: one event, then the end.
  grpc::ClientContext ctx2;
  SetDeadline(ctx2);
  auto again = exp_stub_->WatchExperiment(&ctx2, request);
  int n = 0;
  while (again->Read(&event)) ++n;
  EXPECT_TRUE(again->Finish().ok());
  EXPECT_EQ(n, 1);
}

TEST_F(GrpcServicesTest, CancelEndsAnOpenWatchWithACancelledEvent) {
  const dolsim::v1::Experiment submitted = Submit(SmallSpec(2, 100000));  // long runs
  grpc::ClientContext ctx;
  SetDeadline(ctx, 60);
  dolsim::v1::WatchExperimentRequest request;
  request.set_id(submitted.id());
  auto reader = exp_stub_->WatchExperiment(&ctx, request);
  dolsim::v1::ExperimentEvent event;
  ASSERT_TRUE(reader->Read(&event));
  ASSERT_TRUE(WaitFor([&] { return jobs_->Progress(submitted.id()).runs == 2; }));
  grpc::ClientContext cancel_ctx;
  SetDeadline(cancel_ctx);
  dolsim::v1::CancelExperimentRequest cancel;
  cancel.set_id(submitted.id());
  dolsim::v1::Experiment cancelled;
  ASSERT_TRUE(exp_stub_->CancelExperiment(&cancel_ctx, cancel, &cancelled).ok());
  EXPECT_EQ(cancelled.state(), dolsim::v1::CANCELLED);
  EXPECT_EQ(cancelled.runs_cancelled(), 8);
  dolsim::v1::JobState last = dolsim::v1::JOB_STATE_UNSPECIFIED;
  while (reader->Read(&event)) last = event.experiment().state();
  EXPECT_TRUE(reader->Finish().ok());
  EXPECT_EQ(last, dolsim::v1::CANCELLED);
}

TEST_F(GrpcServicesTest, ClientCancelAndServerShutdownEndOpenWatches) {
  const dolsim::v1::Experiment submitted = Submit(SmallSpec(2, 100000));
  dolsim::v1::WatchExperimentRequest request;
  request.set_id(submitted.id());
  dolsim::v1::ExperimentEvent event;
  {
    grpc::ClientContext ctx;
    SetDeadline(ctx);
    auto reader = exp_stub_->WatchExperiment(&ctx, request);
    ASSERT_TRUE(reader->Read(&event));
    ASSERT_TRUE(reader->Read(&event));  // a heartbeat
    ctx.TryCancel();
    while (reader->Read(&event)) {
    }
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  grpc::ClientContext ctx;
  SetDeadline(ctx);
  auto reader = exp_stub_->WatchExperiment(&ctx, request);
  ASSERT_TRUE(reader->Read(&event));
  const auto t0 = Clock::now();
  Stop();  // the stream ends, the running runs go back to the queue
  while (reader->Read(&event)) {
  }
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 3.0);
  auto db = storage::Database::Open(path_.path(), {.read_only = true});
  ASSERT_TRUE(db.ok());
  auto counts = (*db)->CountRuns(submitted.id());
  EXPECT_EQ(counts->queued, 8);
  EXPECT_EQ(counts->running, 0);
}

// The threads of this process (the test's, the client's and the server's).
int ThreadCount() {
  int n = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator("/proc/self/task")) ++n;
  return n;
}

// An open WatchExperiment stream holds no server thread (they are served asynchronously on one
// thread): 300 open streams, each past its first event, add a handful of threads at most (the
// synchronous server made one per stream: 1 000 watches were 1 021 threads). Each stream ends
// when its client cancels it, and the streams of every experiment keep getting heartbeats.
TEST_F(GrpcServicesTest, OpenWatchesHoldNoThreads) {
  const dolsim::v1::Experiment submitted = Submit(SmallSpec(2, 100000));
  dolsim::v1::WatchExperimentRequest request;
  request.set_id(submitted.id());
  constexpr int kStreams = 300;
  struct Stream {
    grpc::ClientContext ctx;
    std::unique_ptr<grpc::ClientReader<dolsim::v1::ExperimentEvent>> reader;
  };
  std::vector<std::unique_ptr<Stream>> streams;
  dolsim::v1::ExperimentEvent event;
  // One stream first, so that the server's and the channel's threads have started.
  const int before = [&] {
    auto s = std::make_unique<Stream>();
    SetDeadline(s->ctx);
    s->reader = exp_stub_->WatchExperiment(&s->ctx, request);
    EXPECT_TRUE(s->reader->Read(&event));
    streams.push_back(std::move(s));
    return ThreadCount();
  }();
  for (int i = 1; i < kStreams; ++i) {
    auto s = std::make_unique<Stream>();
    SetDeadline(s->ctx);
    s->reader = exp_stub_->WatchExperiment(&s->ctx, request);
    ASSERT_TRUE(s->reader->Read(&event)) << "stream " << i;
    EXPECT_EQ(event.experiment().id(), submitted.id());
    streams.push_back(std::move(s));
  }
  EXPECT_EQ(experiments_->open_watch_streams(), kStreams);
  const int after = ThreadCount();
  EXPECT_LE(after - before, 8) << before << " threads with one stream, " << after << " with "
                               << kStreams;
  // Every stream still gets its heartbeat (at least one event every 500 ms).
  for (auto& s : streams) ASSERT_TRUE(s->reader->Read(&event));
  for (auto& s : streams) s->ctx.TryCancel();
  for (auto& s : streams) {
    while (s->reader->Read(&event)) {
    }
    EXPECT_EQ(s->reader->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  const auto t0 = Clock::now();
  while (experiments_->open_watch_streams() > 0 && Clock::now() - t0 < std::chrono::seconds(10)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(experiments_->open_watch_streams(), 0);
}

TEST_F(GrpcServicesTest, TracesStreamInChunks) {
  const dolsim::v1::Experiment submitted = Submit(SmallSpec(1, 1200));
  ASSERT_EQ(WaitForEnd(*jobs_, submitted.id()), RunState::kSucceeded);
  auto reader = jobs_->readers().Acquire();
  storage::RunRow run;
  const std::vector<storage::RunRow> runs = *(*reader)->ListRuns(submitted.id());
  for (const auto& r : runs) {
    if (r.group_size == 2) run = r;
  }
  grpc::ClientContext ctx;
  SetDeadline(ctx);
  dolsim::v1::GetPlTraceRequest request;
  request.set_run_id(run.id);
  request.set_step_s(0.05);  // 2 x 24 001 points: 5 chunks
  auto stream = trace_stub_->GetPlTrace(&ctx, request);
  dolsim::v1::PlTraceChunk chunk;
  int chunks = 0;
  size_t points = 0;
  while (stream->Read(&chunk)) {
    ++chunks;
    EXPECT_LE(chunk.points_size(), 10000);
    points += static_cast<size_t>(chunk.points_size());
    EXPECT_TRUE(chunk.next_page_token().empty());
  }
  ASSERT_TRUE(stream->Finish().ok());
  EXPECT_EQ(points, 48002u);
  EXPECT_EQ(chunks, 5);

  grpc::ClientContext ctx2;
  SetDeadline(ctx2);
  dolsim::v1::ExportTraceRequest export_request;
  export_request.set_run_id(run.id);
  auto csv_stream = trace_stub_->ExportTrace(&ctx2, export_request);
  dolsim::v1::ExportTraceChunk csv_chunk;
  std::string csv;
  while (csv_stream->Read(&csv_chunk)) csv += csv_chunk.csv();
  ASSERT_TRUE(csv_stream->Finish().ok());
  EXPECT_EQ(static_cast<size_t>(std::count(csv.begin(), csv.end(), '\n')),
            (*reader)->GetPlChanges({.run_id = run.id})->size() + 1);
}

}  // namespace
}  // namespace dolsim::service
