// RunSanet: one SANET simulation to its end, with the entropy bounds, traces through the sink
// in batches and the run summary (thesis Sec. 6.7-6.9).
#include "dolsim/sanet/sanet_run.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "dolsim/core/random.h"
#include "dolsim/sanet/social_entropy.h"
#include "sanet/sanet_simulation.h"

namespace dolsim::sanet {

namespace {

constexpr size_t kSinkBatch = 512;
constexpr uint64_t kEventsPerPoll = 1024;  // cancel / progress polled every this many events

void FlushTraces(SanetSimulation& sim, SanetSink* sink, size_t* entropy_sent, size_t* snaps_sent) {
  if (sink == nullptr) return;
  auto& e = sim.entropy_samples();
  auto& s = sim.snapshots();
  if (e.size() > *entropy_sent) {
    sink->OnEntropy(std::span<const EntropySample>(e.data() + *entropy_sent, e.size() - *entropy_sent));
    *entropy_sent = e.size();
  }
  if (s.size() > *snaps_sent) {
    sink->OnTaskSnapshots(std::span<const TaskSnapshot>(s.data() + *snaps_sent, s.size() - *snaps_sent));
    *snaps_sent = s.size();
  }
}

double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

SanetRunResult RunSanet(const SanetRunConfig& config, SanetSink* sink, const RunControl& control) {
  SanetSimulation sim(config);
  SanetRunResult r;
  r.motes = sim.motes();
  r.robots = sim.robots();

  // Sec. 6.9 bounds, by the configured method, from the t = 0 placement.
  std::vector<sanet::AgentPoint> start(static_cast<size_t>(sim.agents()));
  const double side = config.scenario.area_side_m;
  for (int a = 0; a < sim.agents(); ++a) {
    start[a].p.fill(1.0 / kNumTasks);
    start[a].x_norm = std::clamp(sim.position(a).x / side, 0.0, 1.0);
    start[a].y_norm = std::clamp(sim.position(a).y / side, 0.0, 1.0);
    start[a].mobile = sim.is_robot(a);
  }
  const EntropyMethod method = config.measurement.entropy_method;
  r.lower_bound = sanet::EntropyLowerBound(start, method);
  if (config.measurement.upper_bound_starts > 0) {
    r.upper_bound_estimate =
        sanet::EstimateEntropyUpperBound(start, method, config.measurement.upper_bound_starts,
                                            config.measurement.upper_bound_iterations,
                                            MixSeed({config.run_seed, 0x5550B0D5ull}))
            .median;
  }

  size_t entropy_sent = 0, snaps_sent = 0;
  bool more = true;
  while (more) {
    more = sim.RunUntil(config.duration_s, kEventsPerPoll);
    if (control.cancel != nullptr && control.cancel->load(std::memory_order_relaxed)) {
      r.cancelled = true;
      break;
    }
    if (control.progress_s != nullptr) {
      control.progress_s->store(sim.now_s(), std::memory_order_relaxed);
    }
    if (sim.entropy_samples().size() + sim.snapshots().size() >= entropy_sent + snaps_sent + kSinkBatch) {
      FlushTraces(sim, sink, &entropy_sent, &snaps_sent);
    }
  }
  FlushTraces(sim, sink, &entropy_sent, &snaps_sent);
  if (control.progress_s != nullptr) control.progress_s->store(sim.now_s());

  r.simulated_s = sim.now_s();
  r.events = sim.events();
  r.packets = sim.all_counters();
  if (!sim.entropy_samples().empty()) {
    const EntropySample& last = sim.entropy_samples().back();
    r.final_entropy = method == EntropyMethod::kSingleLinkage ? last.single_linkage : last.balch_cu;
  }
  int64_t originated = 0, delivered = 0;
  for (PacketType t : {PacketType::kTemperature, PacketType::kSound, PacketType::kVideo}) {
    originated += r.packets[static_cast<int>(t)].originated;
    delivered += r.packets[static_cast<int>(t)].delivered_to_base;
  }
  r.delivery_ratio = originated > 0 ? static_cast<double>(delivered) / originated : 0.0;
  r.help = sim.help();
  std::vector<double> times;
  for (const HelpRecord& h : r.help) {
    ++r.help_raised;
    if (!std::isnan(h.served_s)) {
      ++r.help_served;
      times.push_back(h.served_s - h.raised_s);
    }
  }
  r.help_served_ratio = r.help_raised > 0 ? static_cast<double>(r.help_served) / r.help_raised : 0.0;
  r.median_time_to_serve_s = Median(std::move(times));
  r.final_p.resize(static_cast<size_t>(sim.agents()));
  for (int a = 0; a < sim.agents(); ++a) r.final_p[a] = sim.TaskProbabilities(a);
  return r;
}

}  // namespace dolsim::sanet
