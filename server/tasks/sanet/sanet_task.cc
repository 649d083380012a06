// The SANET task: its factors as storage fields (robots in RunRow::group_size, the help density
// in RunRow::density, which storage keeps in sanet_factors since schema version 9), the adapter (spec::ToSanetRunConfig), RunSanet
// with a sink that collects the entropy trace and the task snapshots as storage rows, and
// Database::StoreSanetRunOutput.
#include "sanet/sanet_task.h"

#include <chrono>
#include <cmath>
#include <span>
#include <string>

#include "dolsim/sanet/sanet_run.h"
#include "dolsim/spec/sanet_adapter.h"
#include "sanet/sanet_summary.h"
#include "task_util.h"

namespace dolsim::tasks {
namespace {

// Collects one SANET run's traces as storage rows.
class SanetCollectingSink : public sanet::SanetSink {
 public:
  explicit SanetCollectingSink(storage::SanetRunOutput& out) : out_(out) {}
  void OnEntropy(std::span<const sanet::EntropySample> samples) override {
    for (const sanet::EntropySample& e : samples) {
      out_.entropy.push_back(storage::EntropyRow{e.t_s, e.single_linkage, e.balch_cu});
    }
  }
  void OnTaskSnapshots(std::span<const sanet::TaskSnapshot> snapshots) override {
    for (const sanet::TaskSnapshot& t : snapshots) {
      storage::TaskSnapshotRow row;
      row.t_s = t.t_s;
      row.agent = t.agent;
      row.kind = static_cast<int32_t>(t.kind);
      row.x_m = t.x_m;
      row.y_m = t.y_m;
      for (int k = 0; k < sanet::kNumTasks && k < storage::kSanetTasks; ++k) {
        row.p[static_cast<size_t>(k)] = t.p[static_cast<size_t>(k)];
      }
      out_.snapshots.push_back(row);
    }
  }

 private:
  storage::SanetRunOutput& out_;
};

class Sanet final : public Task {
 public:
  spec::RunKind kind() const override { return spec::RunKind::kSanet; }
  std::string_view name() const override { return "sanet"; }

  // policy, robot_kind and fidelity stay '' and speed_factors empty.
  storage::RunRow ToRunRow(const spec::RunPlan& p) const override {
    storage::RunRow r = internal::CommonRunRow(p);
    r.group_size = p.sanet().robots;
    r.density = p.sanet().help_density;
    return r;
  }

  absl::StatusOr<spec::RunPlan> PlanFromRow(const storage::RunRow& row,
                                            const dolsim::v1::ExperimentSpec& spec) const override {
    spec::RunPlan p;
    p.factors = spec::SanetFactors{row.group_size, row.density};
    if (absl::Status s = internal::SetCommonPlan(row, spec, p); !s.ok()) return s;
    return p;
  }

  PreparedRun Prepare(const dolsim::v1::ExperimentSpec& spec,
                      const spec::RunPlan& plan) const override {
    return PreparedRun{spec::ToSanetRunConfig(spec, plan)};
  }

  ExecutedRun Execute(const PreparedRun& prepared, const RunControl& control) const override {
    using Clock = std::chrono::steady_clock;
    const auto& config = std::get<sanet::SanetRunConfig>(prepared.config);
    ExecutedRun run;
    storage::SanetRunOutput& out = run.output.emplace<storage::SanetRunOutput>();
    SanetCollectingSink sink(out);
    const auto t0 = Clock::now();
    const sanet::SanetRunResult r = sanet::RunSanet(config, &sink, control);
    out.wall_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    run.cancelled = r.cancelled;
    storage::SanetResultRow& res = out.result;
    res.motes = r.motes;
    res.robots = r.robots;
    res.simulated_s = r.simulated_s;
    res.events = static_cast<int64_t>(r.events);
    res.entropy_method = std::string(sanet::ToString(config.measurement.entropy_method));
    res.lower_bound = r.lower_bound;
    res.upper_bound_estimate = r.upper_bound_estimate;
    res.final_entropy = r.final_entropy;
    res.delivery_ratio = r.delivery_ratio;
    res.help_raised = r.help_raised;
    res.help_served = r.help_served;
    res.help_served_ratio = r.help_served_ratio;
    res.median_time_to_serve_s = r.median_time_to_serve_s;
    for (int t = 0; t < sanet::kNumPacketTypes; ++t) {
      const sanet::PacketCounters& c = r.packets[static_cast<size_t>(t)];
      out.packets.push_back(storage::PacketCounterRow{
          std::string(sanet::ToString(static_cast<sanet::PacketType>(t))), c.originated,
          c.transmissions, c.delivered_to_base, c.filtered, c.route_failures, c.mac_drops,
          c.collisions});
    }
    out.help.reserve(r.help.size());
    for (const sanet::HelpRecord& h : r.help) {
      out.help.push_back(storage::HelpRow{h.mote, h.raised_s, h.served_s, h.robot});
    }
    return run;
  }

  ExecutedRun Cancelled(double simulated_s) const override {
    ExecutedRun run;
    run.cancelled = true;
    run.output.emplace<storage::SanetRunOutput>().result.simulated_s = simulated_s;
    return run;
  }

  absl::Status Store(storage::Database& db, int64_t run_id,
                     const ExecutedRun& run) const override {
    return db.StoreSanetRunOutput(run_id, run.sanet());
  }

  // Robots and help density are RunRow's group_size and density (sanet_factors).
  void SetRunFactors(const storage::RunRow& r, dolsim::v1::Run& run) const override {
    run.set_robots(r.group_size);
    run.set_help_density(r.density);
  }

  absl::StatusOr<dolsim::v1::RunResult> StoredResult(storage::Database& reader,
                                                     const storage::RunRow& run) const override {
    absl::StatusOr<storage::SanetRunResultRow> r = reader.GetSanetRunResult(run.id);
    if (!r.ok()) return r.status();
    dolsim::v1::RunResult out;
    out.set_run_id(run.id);
    out.set_simulated_s(r->result.simulated_s);
    dolsim::v1::SanetRunResult* sr = out.mutable_sanet();
    const storage::SanetResultRow& x = r->result;
    sr->set_motes(x.motes);
    sr->set_robots(x.robots);
    sr->set_events(static_cast<uint64_t>(x.events));
    sr->set_entropy_method(x.entropy_method);
    sr->set_lower_bound(x.lower_bound);
    sr->set_upper_bound_estimate(x.upper_bound_estimate);
    sr->set_final_entropy(x.final_entropy);
    sr->set_delivery_ratio(x.delivery_ratio);
    sr->set_help_raised(x.help_raised);
    sr->set_help_served(x.help_served);
    sr->set_help_served_ratio(x.help_served_ratio);
    if (!std::isnan(x.median_time_to_serve_s)) {
      sr->set_median_time_to_serve_s(x.median_time_to_serve_s);
    }
    for (const storage::PacketCounterRow& p : r->packets) {
      dolsim::v1::PacketCounters* c = sr->add_packets();
      c->set_type(p.type);
      c->set_originated(p.originated);
      c->set_transmissions(p.transmissions);
      c->set_delivered_to_base(p.delivered_to_base);
      c->set_filtered(p.filtered);
      c->set_route_failures(p.route_failures);
      c->set_mac_drops(p.mac_drops);
      c->set_collisions(p.collisions);
    }
    for (const storage::HelpRow& h : r->help) {
      dolsim::v1::HelpRecord* hr = sr->add_help();
      hr->set_mote(h.mote);
      hr->set_raised_s(h.raised_s);
      if (!std::isnan(h.served_s)) hr->set_served_s(h.served_s);
      hr->set_robot(h.robot);
    }
    return out;
  }

  absl::StatusOr<dolsim::v1::ExperimentSummary> Summarize(
      storage::Database& reader, const storage::ExperimentRow& experiment,
      const std::vector<storage::RunRow>& runs) const override {
    return SummarizeSanet(reader, experiment, runs);
  }
  std::span<const std::string_view> TraceCalls() const override { return kTraceCalls; }
  std::string_view DistributionCall() const override { return "GetTaskDistribution"; }
  std::string_view Title() const override { return "SANET"; }
  std::string_view RunsAdjective() const override { return "SANET"; }

 private:
  static constexpr std::string_view kTraceCalls[] = {"GetEntropyTrace", "GetTaskSnapshots"};
};

}  // namespace

const Task& SanetTask() {
  static const Sanet task;
  return task;
}

}  // namespace dolsim::tasks
