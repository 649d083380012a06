#include "dolsim/workers/wire.h"

#include <cmath>
#include <string_view>

#include "absl/strings/str_cat.h"
#include "dolsim/common/status_macros.h"

namespace dolsim::workers {
namespace {

using dolsim::v1::CompleteChunk;

template <typename... Columns>
bool SameSizes(int n, const Columns&... c) {
  return ((c.size() == n) && ...);
}

absl::Status CheckCount(const char* what, int64_t announced) {
  if (announced < 0 || announced > kMaxTraceRows) {
    return absl::InvalidArgumentError(absl::StrCat("Complete: header.", what, ": ", announced,
                                                   " is out of range; allowed [0, ",
                                                   kMaxTraceRows, "]"));
  }
  return absl::OkStatus();
}

absl::Status TooMany(const char* what, int64_t announced) {
  return absl::InvalidArgumentError(absl::StrCat("Complete: more ", what,
                                                 " rows than the header announced (", announced,
                                                 ")"));
}

}  // namespace

bool WriteCompleteChunks(const std::string& lease_id, const runner::ExecutedRun& run,
                         const std::function<bool(const CompleteChunk&)>& write,
                         size_t rows_per_chunk) {
  if (rows_per_chunk == 0) rows_per_chunk = kRowsPerChunk;
  CompleteChunk chunk;
  dolsim::v1::CompleteHeader& h = *chunk.mutable_header();
  h.set_lease_id(lease_id);
  if (run.kind() == spec::RunKind::kSanet) {
    const storage::SanetRunOutput& o = run.sanet();
    h.set_wall_seconds(o.wall_seconds);
    dolsim::v1::SanetOutcome& s = *h.mutable_sanet();
    const storage::SanetResultRow& r = o.result;
    s.set_motes(r.motes);
    s.set_robots(r.robots);
    s.set_simulated_s(r.simulated_s);
    s.set_events(r.events);
    s.set_entropy_method(r.entropy_method);
    s.set_lower_bound(r.lower_bound);
    s.set_upper_bound_estimate(r.upper_bound_estimate);
    s.set_final_entropy(r.final_entropy);
    s.set_delivery_ratio(r.delivery_ratio);
    s.set_help_raised(r.help_raised);
    s.set_help_served(r.help_served);
    s.set_help_served_ratio(r.help_served_ratio);
    s.set_median_time_to_serve_s(r.median_time_to_serve_s);
    for (const storage::PacketCounterRow& p : o.packets) {
      dolsim::v1::PacketCounters& c = *s.add_packets();
      c.set_type(p.type);
      c.set_originated(p.originated);
      c.set_transmissions(p.transmissions);
      c.set_delivered_to_base(p.delivered_to_base);
      c.set_filtered(p.filtered);
      c.set_route_failures(p.route_failures);
      c.set_mac_drops(p.mac_drops);
      c.set_collisions(p.collisions);
    }
    for (const storage::HelpRow& hr : o.help) {
      dolsim::v1::HelpRecord& c = *s.add_help();
      c.set_mote(hr.mote);
      c.set_raised_s(hr.raised_s);
      if (!std::isnan(hr.served_s)) c.set_served_s(hr.served_s);  // absent: not served
      c.set_robot(hr.robot);
    }
    h.set_entropy(static_cast<int64_t>(o.entropy.size()));
    h.set_task_snapshots(static_cast<int64_t>(o.snapshots.size()));
    if (!write(chunk)) return false;
    for (size_t i = 0; i < o.entropy.size(); i += rows_per_chunk) {
      CompleteChunk c;
      dolsim::v1::EntropyRows& e = *c.mutable_entropy();
      for (size_t j = i; j < o.entropy.size() && j < i + rows_per_chunk; ++j) {
        e.add_t_s(o.entropy[j].t_s);
        e.add_single_linkage(o.entropy[j].single_linkage);
        e.add_balch_cu(o.entropy[j].balch_cu);
      }
      if (!write(c)) return false;
    }
    for (size_t i = 0; i < o.snapshots.size(); i += rows_per_chunk) {
      CompleteChunk c;
      dolsim::v1::TaskSnapshotRows& t = *c.mutable_task_snapshots();
      for (size_t j = i; j < o.snapshots.size() && j < i + rows_per_chunk; ++j) {
        const storage::TaskSnapshotRow& row = o.snapshots[j];
        t.add_t_s(row.t_s);
        t.add_agent(row.agent);
        t.add_kind(row.kind);
        t.add_x_m(row.x_m);
        t.add_y_m(row.y_m);
        t.add_p1(row.p[0]);
        t.add_p2(row.p[1]);
        t.add_p3(row.p[2]);
        t.add_p4(row.p[3]);
      }
      if (!write(c)) return false;
    }
    return true;
  }
  const storage::RunOutput& o = run.foraging();
  h.set_wall_seconds(o.wall_seconds);
  dolsim::v1::ForagingOutcome& f = *h.mutable_foraging();
  f.set_prey_appeared(o.result.prey_appeared);
  f.set_prey_retrieved(o.result.prey_retrieved);
  f.set_group_duty_time_s(o.result.group_duty_time_s);
  f.set_efficiency(o.result.efficiency);
  f.set_simulated_s(o.result.simulated_s);
  for (const storage::RobotResultRow& r : o.result.robots) {
    dolsim::v1::RobotResult& c = *f.add_robots();
    c.set_robot(r.robot);
    c.set_speed_factor(r.speed_factor);
    c.set_retrieved(r.retrieved);
    c.set_failures(r.failures);
    c.set_duty_time_s(r.duty_time_s);
    c.set_final_pl(r.final_pl);
    c.set_final_mean_rest_s(r.final_mean_rest_s);
    c.set_final_class(std::string(storage::ToString(r.final_class)));
  }
  h.set_pl_changes(static_cast<int64_t>(o.pl_changes.size()));
  h.set_transitions(static_cast<int64_t>(o.transitions.size()));
  if (!write(chunk)) return false;
  for (size_t i = 0; i < o.pl_changes.size(); i += rows_per_chunk) {
    CompleteChunk c;
    dolsim::v1::PlChangeRows& p = *c.mutable_pl_changes();
    for (size_t j = i; j < o.pl_changes.size() && j < i + rows_per_chunk; ++j) {
      p.add_robot(o.pl_changes[j].robot);
      p.add_t_s(o.pl_changes[j].t_s);
      p.add_pl(o.pl_changes[j].pl);
      p.add_tl_s(o.pl_changes[j].tl_s);
    }
    if (!write(c)) return false;
  }
  for (size_t i = 0; i < o.transitions.size(); i += rows_per_chunk) {
    CompleteChunk c;
    dolsim::v1::TransitionRows& t = *c.mutable_transitions();
    for (size_t j = i; j < o.transitions.size() && j < i + rows_per_chunk; ++j) {
      t.add_robot(o.transitions[j].robot);
      t.add_t_s(o.transitions[j].t_s);
      t.add_from_state(o.transitions[j].from_state);
      t.add_to_state(o.transitions[j].to_state);
    }
    if (!write(c)) return false;
  }
  return true;
}

absl::Status CompleteAssembler::Add(const CompleteChunk& chunk) {
  if (chunk.has_header()) {
    if (have_header_) return absl::InvalidArgumentError("Complete: a second header");
    const dolsim::v1::CompleteHeader& h = chunk.header();
    if (h.lease_id().empty()) return absl::InvalidArgumentError("Complete: header.lease_id is empty");
    for (auto [what, n] : {std::pair<const char*, int64_t>{"pl_changes", h.pl_changes()},
                           {"transitions", h.transitions()},
                           {"entropy", h.entropy()},
                           {"task_snapshots", h.task_snapshots()}}) {
      RETURN_IF_ERROR(CheckCount(what, n));
    }
    if (h.outcome_case() == dolsim::v1::CompleteHeader::OUTCOME_NOT_SET) {
      return absl::InvalidArgumentError("Complete: header has no outcome (foraging or sanet)");
    }
    have_header_ = true;
    lease_id_ = h.lease_id();
    header_ = h;
    if (h.has_sanet()) {
      if (h.pl_changes() != 0 || h.transitions() != 0) {
        return absl::InvalidArgumentError("Complete: a SANET run with foraging traces");
      }
      storage::SanetRunOutput& o = run_.output.emplace<storage::SanetRunOutput>();
      const dolsim::v1::SanetOutcome& s = h.sanet();
      o.wall_seconds = h.wall_seconds();
      storage::SanetResultRow& r = o.result;
      r.motes = s.motes();
      r.robots = s.robots();
      r.simulated_s = s.simulated_s();
      r.events = s.events();
      r.entropy_method = s.entropy_method();
      r.lower_bound = s.lower_bound();
      r.upper_bound_estimate = s.upper_bound_estimate();
      r.final_entropy = s.final_entropy();
      r.delivery_ratio = s.delivery_ratio();
      r.help_raised = s.help_raised();
      r.help_served = s.help_served();
      r.help_served_ratio = s.help_served_ratio();
      r.median_time_to_serve_s = s.median_time_to_serve_s();
      for (const dolsim::v1::PacketCounters& c : s.packets()) {
        o.packets.push_back(storage::PacketCounterRow{c.type(), c.originated(), c.transmissions(),
                                                      c.delivered_to_base(), c.filtered(),
                                                      c.route_failures(), c.mac_drops(),
                                                      c.collisions()});
      }
      for (const dolsim::v1::HelpRecord& c : s.help()) {
        o.help.push_back(storage::HelpRow{c.mote(), c.raised_s(),
                                          c.has_served_s() ? c.served_s() : std::nan(""),
                                          c.robot()});
      }
      o.entropy.reserve(static_cast<size_t>(std::min<int64_t>(h.entropy(), 1 << 20)));
      o.snapshots.reserve(static_cast<size_t>(std::min<int64_t>(h.task_snapshots(), 1 << 20)));
    } else {
      if (h.entropy() != 0 || h.task_snapshots() != 0) {
        return absl::InvalidArgumentError("Complete: a foraging run with SANET traces");
      }
      storage::RunOutput& o = run_.output.emplace<storage::RunOutput>();
      const dolsim::v1::ForagingOutcome& f = h.foraging();
      o.wall_seconds = h.wall_seconds();
      o.result.prey_appeared = f.prey_appeared();
      o.result.prey_retrieved = f.prey_retrieved();
      o.result.group_duty_time_s = f.group_duty_time_s();
      o.result.efficiency = f.efficiency();
      o.result.simulated_s = f.simulated_s();
      for (const dolsim::v1::RobotResult& c : f.robots()) {
        absl::StatusOr<storage::RobotClass> cls = storage::ParseRobotClass(c.final_class());
        if (!cls.ok()) {
          return absl::InvalidArgumentError(absl::StrCat(
              "Complete: header.foraging.robots.final_class: '", c.final_class(),
              "' is not FORAGER, UNDECIDED or LOAFER"));
        }
        o.result.robots.push_back(storage::RobotResultRow{
            c.robot(), c.speed_factor(), c.retrieved(), c.failures(), c.duty_time_s(),
            c.final_pl(), c.final_mean_rest_s(), *cls});
      }
      o.pl_changes.reserve(static_cast<size_t>(std::min<int64_t>(h.pl_changes(), 1 << 20)));
      o.transitions.reserve(static_cast<size_t>(std::min<int64_t>(h.transitions(), 1 << 20)));
    }
    return absl::OkStatus();
  }
  if (!have_header_) return absl::InvalidArgumentError("Complete: the first chunk must be the header");
  switch (chunk.chunk_case()) {
    case CompleteChunk::kPlChanges: {
      const auto& c = chunk.pl_changes();
      const int n = c.robot_size();
      if (!SameSizes(n, c.t_s(), c.pl(), c.tl_s())) {
        return absl::InvalidArgumentError("Complete: pl_changes columns of different lengths");
      }
      // A SANET run's header announced none (checked above).
      if (run_.kind() != spec::RunKind::kForaging) {
        return n > 0 ? TooMany("pl_changes", header_.pl_changes()) : absl::OkStatus();
      }
      auto& v = run_.foraging().pl_changes;
      if (static_cast<int64_t>(v.size()) + n > header_.pl_changes()) {
        return TooMany("pl_changes", header_.pl_changes());
      }
      for (int i = 0; i < n; ++i) {
        v.push_back(storage::PlChangeRow{c.robot(i), c.t_s(i), 0, c.pl(i), c.tl_s(i)});
      }
      return absl::OkStatus();
    }
    case CompleteChunk::kTransitions: {
      const auto& c = chunk.transitions();
      const int n = c.robot_size();
      if (!SameSizes(n, c.t_s(), c.from_state(), c.to_state())) {
        return absl::InvalidArgumentError("Complete: transitions columns of different lengths");
      }
      if (run_.kind() != spec::RunKind::kForaging) {
        return n > 0 ? TooMany("transitions", header_.transitions()) : absl::OkStatus();
      }
      auto& v = run_.foraging().transitions;
      if (static_cast<int64_t>(v.size()) + n > header_.transitions()) {
        return TooMany("transitions", header_.transitions());
      }
      for (int i = 0; i < n; ++i) {
        v.push_back(storage::TransitionRow{c.robot(i), 0, c.t_s(i), c.from_state(i),
                                           c.to_state(i)});
      }
      return absl::OkStatus();
    }
    case CompleteChunk::kEntropy: {
      if (run_.kind() != spec::RunKind::kSanet) return TooMany("entropy", 0);
      const auto& c = chunk.entropy();
      const int n = c.t_s_size();
      if (!SameSizes(n, c.single_linkage(), c.balch_cu())) {
        return absl::InvalidArgumentError("Complete: entropy columns of different lengths");
      }
      auto& v = run_.sanet().entropy;
      if (static_cast<int64_t>(v.size()) + n > header_.entropy()) {
        return TooMany("entropy", header_.entropy());
      }
      for (int i = 0; i < n; ++i) {
        v.push_back(storage::EntropyRow{c.t_s(i), c.single_linkage(i), c.balch_cu(i)});
      }
      return absl::OkStatus();
    }
    case CompleteChunk::kTaskSnapshots: {
      if (run_.kind() != spec::RunKind::kSanet) return TooMany("task_snapshots", 0);
      const auto& c = chunk.task_snapshots();
      const int n = c.t_s_size();
      if (!SameSizes(n, c.agent(), c.kind(), c.x_m(), c.y_m(), c.p1(), c.p2(), c.p3(), c.p4())) {
        return absl::InvalidArgumentError("Complete: task_snapshots columns of different lengths");
      }
      auto& v = run_.sanet().snapshots;
      if (static_cast<int64_t>(v.size()) + n > header_.task_snapshots()) {
        return TooMany("task_snapshots", header_.task_snapshots());
      }
      for (int i = 0; i < n; ++i) {
        storage::TaskSnapshotRow r;
        r.t_s = c.t_s(i);
        r.agent = c.agent(i);
        r.kind = c.kind(i);
        r.x_m = c.x_m(i);
        r.y_m = c.y_m(i);
        r.p = {c.p1(i), c.p2(i), c.p3(i), c.p4(i)};
        v.push_back(r);
      }
      return absl::OkStatus();
    }
    default:
      return absl::InvalidArgumentError("Complete: an empty chunk");
  }
}

absl::StatusOr<runner::ExecutedRun> CompleteAssembler::Finish() {
  if (!have_header_) return absl::InvalidArgumentError("Complete: no header was sent");
  const auto missing = [](const char* what, size_t got, int64_t announced) {
    return absl::InvalidArgumentError(absl::StrCat("Complete: ", got, " ", what,
                                                   " rows arrived, the header announced ",
                                                   announced));
  };
  if (run_.kind() == spec::RunKind::kSanet) {
    const storage::SanetRunOutput& o = run_.sanet();
    if (static_cast<int64_t>(o.entropy.size()) != header_.entropy()) {
      return missing("entropy", o.entropy.size(), header_.entropy());
    }
    if (static_cast<int64_t>(o.snapshots.size()) != header_.task_snapshots()) {
      return missing("task_snapshots", o.snapshots.size(), header_.task_snapshots());
    }
  } else {
    const storage::RunOutput& o = run_.foraging();
    if (static_cast<int64_t>(o.pl_changes.size()) != header_.pl_changes()) {
      return missing("pl_changes", o.pl_changes.size(), header_.pl_changes());
    }
    if (static_cast<int64_t>(o.transitions.size()) != header_.transitions()) {
      return missing("transitions", o.transitions.size(), header_.transitions());
    }
  }
  return std::move(run_);
}

storage::RunRow RowOfLeasedRun(const dolsim::v1::LeasedRun& leased) {
  storage::RunRow r;
  r.id = leased.run_id();
  r.experiment_id = leased.experiment_id();
  r.run_index = leased.run_index();
  r.state = storage::RunState::kRunning;
  r.policy = leased.policy();
  r.robot_kind = leased.robot();
  r.fidelity = leased.physics();
  r.group_size = leased.group_size();
  r.density = leased.density();
  r.instance = leased.instance();
  r.speed_factors.assign(leased.speed_factors().begin(), leased.speed_factors().end());
  r.run_seed = leased.run_seed();
  r.instance_seed = leased.instance_seed();
  r.lease_id = leased.lease_id();
  r.factor_levels = leased.factor_levels().empty() ? "[]" : leased.factor_levels();
  return r;
}

void FillLeasedRun(const storage::RunRow& row, dolsim::v1::LeasedRun* out) {
  out->set_run_id(row.id);
  out->set_experiment_id(row.experiment_id);
  out->set_run_index(row.run_index);
  out->set_policy(row.policy);
  out->set_robot(row.robot_kind);
  out->set_physics(row.fidelity);
  out->set_group_size(row.group_size);
  out->set_density(row.density);
  out->set_instance(row.instance);
  for (double f : row.speed_factors) out->add_speed_factors(f);
  out->set_run_seed(row.run_seed);
  out->set_instance_seed(row.instance_seed);
  out->set_factor_levels(row.factor_levels);
}

}  // namespace dolsim::workers
