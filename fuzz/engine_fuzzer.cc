// A validated spec's run plan through the engine adapter (ToForagingRunConfig / ToSanetRunConfig)
// into the engine itself (RunForaging / RunSanet), for a few simulated seconds. The input is a
// spec document, as for spec_fuzzer; the plan run is plans[seed % runs], so the fuzzer picks it
// by mutating "seed".
//
// Harness bounds, applied only after ValidateSpec and CheckCost accepted the spec (they keep each
// input to milliseconds; they are not properties of the code):
// - expansions over kMaxFuzzRuns runs are skipped;
// - the group is cut to kMaxFuzzGroup robots (the plan's first speed factors kept), SANET robots
//   to 4;
// - the run's duration is cut to kMaxFuzzSimulatedS, and further so that a foraging run takes at
//   most kMaxFuzzPhysicsSteps physics steps (runs with more than 10 times that in one control
//   cycle are skipped); a SANET run is cut further so that its cost estimate, scaled to the cut
//   duration, stays under kMaxFuzzEvents kernel events (skipped when that leaves under 0.1 s),
//   and its upper-bound search is capped at 2 starts x 200 iterations; SANET runs whose routing
//   tables would exceed kMaxFuzzTableBytes are skipped (the service allows 1 GiB).
// (500 physics steps and 2e4 events: under ASan and UBSan a run then takes tens of milliseconds;
// 2 000 and 2e5 let a 100-mote SANET input take 2 s of CPU, over the 30 s timeout when the
// machine is loaded.)
//
// Input decoding (LLVMFuzzerCustomMutator below): byte-level mutations of a JSON document are
// almost never a valid spec (1.5 % of the inputs reached the engine with them), so the mutator
// works on the parsed message instead: it changes one to three fields through protobuf reflection
// (numbers scaled by a factor in [1/e, e] or stepped by one, sometimes set to an edge value;
// enums, booleans, repeated elements dropped or doubled, absent sub-messages opened), writes the
// canonical JSON back, and keeps the first of a few tries that ValidateSpec and CheckCost accept.
// One mutation in 8, and every input that does not parse, is left to libFuzzer's byte mutator,
// so the parser and the refusals stay covered (fuzz_spec covers them in depth).
// Properties besides "no crash, no ODE abort, no leak, no UB": the run ends at the cut duration
// (not cancelled); every trace point lies in [0, duration] with P_l in [0, 1]; results are finite
// and consistent (one result per robot, retrieved <= appeared, ratios in [0, 1]).
#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <cstdio>
#include <cstdlib>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "dolsim/foraging/foraging_run.h"
#include "dolsim/ode/ode_thread.h"
#include "dolsim/sanet/sanet_run.h"
#include "dolsim/spec/cost.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/spec/sanet_adapter.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"
#include "fuzz_check.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"
#include "google/protobuf/reflection.h"

namespace {

constexpr int64_t kMaxFuzzRuns = 2048;
constexpr int kMaxFuzzGroup = 4;
constexpr double kMaxFuzzSimulatedS = 5;
constexpr double kMaxFuzzPhysicsSteps = 500;
constexpr double kMaxFuzzEvents = 2e4;
constexpr double kMaxFuzzTableBytes = 64 << 20;  // SANET routing tables (moteGridN 9)

constexpr double kTimeSlackS = 1.0;  // a control step at most (validated <= 1 s)

// Inputs that reached the engine, printed at exit (most inputs are refused before it).
int64_t inputs = 0;
int64_t foraging_runs = 0;
int64_t sanet_runs = 0;

std::string Num(double v) { return std::to_string(v); }

class CheckingSink : public dolsim::foraging::RunSink {
 public:
  CheckingSink(double duration_s, int robots) : duration_s_(duration_s), robots_(robots) {}
  void OnPlChanges(std::span<const dolsim::foraging::PlChange> changes) override {
    for (const auto& c : changes) {
      FUZZ_CHECK(c.t_s >= 0 && c.t_s <= duration_s_ + kTimeSlackS, Num(c.t_s));
      FUZZ_CHECK(c.robot >= 0 && c.robot < robots_, Num(c.robot));
      FUZZ_CHECK(c.pl >= 0 && c.pl <= 1, Num(c.pl));
    }
  }
  void OnStateTransitions(std::span<const dolsim::foraging::StateTransition> ts) override {
    for (const auto& t : ts) {
      FUZZ_CHECK(t.t_s >= 0 && t.t_s <= duration_s_ + kTimeSlackS, Num(t.t_s));
      FUZZ_CHECK(t.robot >= 0 && t.robot < robots_, Num(t.robot));
    }
  }

 private:
  double duration_s_;
  int robots_;
};

class CheckingSanetSink : public dolsim::sanet::SanetSink {
 public:
  explicit CheckingSanetSink(double duration_s) : duration_s_(duration_s) {}
  void OnEntropy(std::span<const dolsim::sanet::EntropySample> samples) override {
    for (const auto& e : samples) {
      FUZZ_CHECK(e.t_s >= 0 && e.t_s <= duration_s_ + kTimeSlackS, Num(e.t_s));
      FUZZ_CHECK(std::isfinite(e.single_linkage) && e.single_linkage >= 0, Num(e.single_linkage));
      FUZZ_CHECK(std::isfinite(e.balch_cu) && e.balch_cu >= 0, Num(e.balch_cu));
    }
  }
  void OnTaskSnapshots(std::span<const dolsim::sanet::TaskSnapshot> snapshots) override {
    for (const auto& s : snapshots) {
      FUZZ_CHECK(s.t_s >= 0 && s.t_s <= duration_s_ + kTimeSlackS, Num(s.t_s));
      for (double p : s.p) FUZZ_CHECK(p >= 0 && p <= 1, Num(p));
    }
  }

 private:
  double duration_s_;
};

void RunForagingPlan(const dolsim::v1::ExperimentSpec& spec, dolsim::spec::RunPlan plan) {
  dolsim::spec::ForagingFactors& f = plan.foraging();
  if (f.group_size > kMaxFuzzGroup) {
    f.group_size = kMaxFuzzGroup;
    if (!f.speed_factors.empty()) f.speed_factors.resize(kMaxFuzzGroup);
    if (!f.speed_pool_indices.empty()) f.speed_pool_indices.resize(kMaxFuzzGroup);
  }
  dolsim::foraging::ForagingRunConfig c = dolsim::spec::ToForagingRunConfig(spec, plan);
  const double physics_step = c.physics_step_s > 0
                                  ? c.physics_step_s
                                  : dolsim::foraging::DefaultPhysicsStepS(c.fidelity);
  c.duration_s = std::min({c.duration_s, kMaxFuzzSimulatedS, kMaxFuzzPhysicsSteps * physics_step});
  // One control cycle is the least a run simulates: at 1 s over 10 us, 1e5 physics steps.
  if (c.control_step_s / physics_step > kMaxFuzzPhysicsSteps * 10) return;
  CheckingSink sink(c.duration_s, c.group_size);
  ++foraging_runs;
  const dolsim::foraging::RunResult r = dolsim::foraging::RunForaging(c, &sink);
  FUZZ_CHECK(!r.cancelled, "cancelled");
  FUZZ_CHECK(r.simulated_s >= c.duration_s - kTimeSlackS && r.simulated_s <= c.duration_s + kTimeSlackS,
             Num(r.simulated_s) + " of " + Num(c.duration_s));
  FUZZ_CHECK(static_cast<int>(r.robots.size()) == c.group_size, Num(r.robots.size()));
  FUZZ_CHECK(r.prey_retrieved >= 0 && r.prey_retrieved <= r.prey_appeared,
             Num(r.prey_retrieved) + " of " + Num(r.prey_appeared));
  FUZZ_CHECK(std::isfinite(r.efficiency) && r.efficiency >= 0, Num(r.efficiency));
  FUZZ_CHECK(std::isfinite(r.group_duty_time_s) && r.group_duty_time_s >= 0,
             Num(r.group_duty_time_s));
  for (const dolsim::foraging::RobotResult& rr : r.robots) {
    FUZZ_CHECK(rr.final_pl >= 0 && rr.final_pl <= 1, Num(rr.final_pl));
    FUZZ_CHECK(rr.duty_time_s >= 0 && rr.duty_time_s <= r.simulated_s + kTimeSlackS,
               Num(rr.duty_time_s));
  }
}

void RunSanetPlan(const dolsim::v1::ExperimentSpec& spec, dolsim::spec::RunPlan plan) {
  plan.sanet().robots = std::min(plan.sanet().robots, 4);
  dolsim::sanet::SanetRunConfig c = dolsim::spec::ToSanetRunConfig(spec, plan);
  const double full = c.duration_s;
  c.duration_s = std::min(c.duration_s, kMaxFuzzSimulatedS);
  // Cut further so that the run's estimated events stay under kMaxFuzzEvents; skipped only when
  // even a tenth of a second is over (a dense mote grid).
  const dolsim::spec::CostEstimate cost = dolsim::spec::EstimateCost(spec);
  if (cost.table_bytes_per_run > kMaxFuzzTableBytes) return;
  const double events_per_s = cost.events_per_run / full;
  if (events_per_s * c.duration_s > kMaxFuzzEvents) c.duration_s = kMaxFuzzEvents / events_per_s;
  if (c.duration_s < 0.1) return;
  c.measurement.upper_bound_starts = std::min(c.measurement.upper_bound_starts, 2);
  c.measurement.upper_bound_iterations = std::min(c.measurement.upper_bound_iterations, 200);
  CheckingSanetSink sink(c.duration_s);
  ++sanet_runs;
  const dolsim::sanet::SanetRunResult r = dolsim::sanet::RunSanet(c, &sink);
  FUZZ_CHECK(!r.cancelled, "cancelled");
  FUZZ_CHECK(r.simulated_s <= c.duration_s + kTimeSlackS, Num(r.simulated_s));
  FUZZ_CHECK(r.robots == plan.sanet().robots, Num(r.robots));
  FUZZ_CHECK(r.delivery_ratio >= 0 && r.delivery_ratio <= 1, Num(r.delivery_ratio));
  FUZZ_CHECK(r.help_served >= 0 && r.help_served <= r.help_raised,
             Num(r.help_served) + " of " + Num(r.help_raised));
  FUZZ_CHECK(std::isfinite(r.lower_bound) && std::isfinite(r.final_entropy),
             Num(r.lower_bound) + ", " + Num(r.final_entropy));
}

// A spec the service would run: parses, validates, passes the default cost ceilings.
bool Runnable(const dolsim::v1::ExperimentSpec& spec) {
  return dolsim::spec::ValidateSpec(spec).ok() &&
         dolsim::spec::CheckCost(spec, dolsim::spec::CostLimits{}).ok();
}

// One reflection-level mutation of a spec (see the top of the file).
class SpecMutator {
 public:
  explicit SpecMutator(unsigned seed) : rng_(seed) {}

  void Mutate(google::protobuf::Message* m) {
    slots_.clear();
    Collect(m, 0);
    if (slots_.empty()) return;
    const Slot& s = slots_[Below(slots_.size())];
    MutateSlot(s);
  }

 private:
  using FD = google::protobuf::FieldDescriptor;
  struct Slot {
    google::protobuf::Message* m;
    const FD* f;
    int index;  // -1: singular field; else the element, or size() for "repeated as a whole"
  };

  size_t Below(size_t n) { return std::uniform_int_distribution<size_t>(0, n - 1)(rng_); }
  bool OneIn(int n) { return Below(static_cast<size_t>(n)) == 0; }
  double Uniform(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng_); }

  // Every scalar of the present message tree, every repeated field, and (now and then) the fields
  // of an absent sub-message, which the mutation then creates.
  void Collect(google::protobuf::Message* m, int depth) {
    const google::protobuf::Descriptor* d = m->GetDescriptor();
    const google::protobuf::Reflection* r = m->GetReflection();
    for (int i = 0; i < d->field_count(); ++i) {
      const FD* f = d->field(i);
      if (f->is_repeated()) {
        slots_.push_back({m, f, r->FieldSize(*m, f)});
        if (f->cpp_type() == FD::CPPTYPE_MESSAGE) {
          for (int k = 0; k < r->FieldSize(*m, f) && depth < 8; ++k) {
            Collect(r->MutableRepeatedMessage(m, f, k), depth + 1);
          }
        } else {
          for (int k = 0; k < r->FieldSize(*m, f); ++k) slots_.push_back({m, f, k});
        }
        continue;
      }
      if (f->cpp_type() == FD::CPPTYPE_MESSAGE) {
        // A oneof member that is not the chosen one is left alone (opening it would switch the
        // spec's kind, which the seeds already cover).
        if (f->containing_oneof() && !r->HasField(*m, f)) continue;
        if (depth < 8 && (r->HasField(*m, f) || OneIn(8))) {
          // Collecting into an absent message creates it; drop it again if nothing was chosen.
          Collect(r->MutableMessage(m, f), depth + 1);
        }
        continue;
      }
      if (f->cpp_type() == FD::CPPTYPE_STRING) continue;  // names and ids: not the engine's
      slots_.push_back({m, f, -1});
    }
  }

  double NewDouble(double v) {
    if (OneIn(8)) {
      static constexpr double kEdges[] = {0, 1, -1, 1e-9, 1e-3, 0.5, 2, 10, 100, 1e6, 5e-324, 1e300};
      return kEdges[Below(std::size(kEdges))];
    }
    if (v == 0 || !std::isfinite(v)) return Uniform(0, 1);
    return v * std::exp(Uniform(-1, 1));
  }
  int64_t NewInt(int64_t v) {
    if (OneIn(8)) {
      static constexpr int64_t kEdges[] = {0, 1, -1, 2, 8, 64, 1000, 1 << 20, INT32_MAX};
      return kEdges[Below(std::size(kEdges))];
    }
    switch (Below(4)) {
      case 0: return v > INT64_MIN ? v - 1 : v;
      case 1: return v < INT64_MAX ? v + 1 : v;
      case 2: return v / 2;
      default: return v <= INT32_MAX && v >= INT32_MIN ? v * 2 : v;
    }
  }

  void MutateSlot(const Slot& s) {
    google::protobuf::Message* m = s.m;
    const google::protobuf::Reflection* r = m->GetReflection();
    const FD* f = s.f;
    if (f->is_repeated() && s.index == r->FieldSize(*m, f)) {
      const int n = r->FieldSize(*m, f);
      if (n > 0 && OneIn(2)) {  // drop the last element, or double one
        r->RemoveLast(m, f);
      } else if (n > 0 && f->cpp_type() == FD::CPPTYPE_MESSAGE) {
        r->AddMessage(m, f)->CopyFrom(r->GetRepeatedMessage(*m, f, static_cast<int>(Below(n))));
      } else if (n > 0) {
        const int k = static_cast<int>(Below(n));
        switch (f->cpp_type()) {
          case FD::CPPTYPE_DOUBLE: r->AddDouble(m, f, NewDouble(r->GetRepeatedDouble(*m, f, k))); break;
          case FD::CPPTYPE_FLOAT: r->AddFloat(m, f, static_cast<float>(NewDouble(r->GetRepeatedFloat(*m, f, k)))); break;
          case FD::CPPTYPE_INT32: r->AddInt32(m, f, static_cast<int32_t>(std::clamp<int64_t>(NewInt(r->GetRepeatedInt32(*m, f, k)), INT32_MIN, INT32_MAX))); break;
          case FD::CPPTYPE_INT64: r->AddInt64(m, f, NewInt(r->GetRepeatedInt64(*m, f, k))); break;
          case FD::CPPTYPE_UINT32: r->AddUInt32(m, f, static_cast<uint32_t>(std::clamp<int64_t>(NewInt(r->GetRepeatedUInt32(*m, f, k)), 0, UINT32_MAX))); break;
          case FD::CPPTYPE_UINT64: r->AddUInt64(m, f, static_cast<uint64_t>(std::max<int64_t>(0, NewInt(static_cast<int64_t>(r->GetRepeatedUInt64(*m, f, k) >> 1))))); break;
          case FD::CPPTYPE_BOOL: r->AddBool(m, f, !r->GetRepeatedBool(*m, f, k)); break;
          case FD::CPPTYPE_ENUM: {
            const google::protobuf::EnumDescriptor* e = f->enum_type();
            r->AddEnum(m, f, e->value(static_cast<int>(Below(e->value_count()))));
            break;
          }
          default: break;
        }
      } else if (f->cpp_type() == FD::CPPTYPE_MESSAGE) {
        r->AddMessage(m, f);
      }
      return;
    }
    const int k = s.index;
    const bool rep = f->is_repeated();
    switch (f->cpp_type()) {
      case FD::CPPTYPE_DOUBLE: {
        const double v = NewDouble(rep ? r->GetRepeatedDouble(*m, f, k) : r->GetDouble(*m, f));
        rep ? r->SetRepeatedDouble(m, f, k, v) : r->SetDouble(m, f, v);
        break;
      }
      case FD::CPPTYPE_FLOAT: {
        const float v = static_cast<float>(NewDouble(rep ? r->GetRepeatedFloat(*m, f, k) : r->GetFloat(*m, f)));
        rep ? r->SetRepeatedFloat(m, f, k, v) : r->SetFloat(m, f, v);
        break;
      }
      case FD::CPPTYPE_INT32: {
        const auto v = static_cast<int32_t>(std::clamp<int64_t>(
            NewInt(rep ? r->GetRepeatedInt32(*m, f, k) : r->GetInt32(*m, f)), INT32_MIN, INT32_MAX));
        rep ? r->SetRepeatedInt32(m, f, k, v) : r->SetInt32(m, f, v);
        break;
      }
      case FD::CPPTYPE_INT64: {
        const int64_t v = NewInt(rep ? r->GetRepeatedInt64(*m, f, k) : r->GetInt64(*m, f));
        rep ? r->SetRepeatedInt64(m, f, k, v) : r->SetInt64(m, f, v);
        break;
      }
      case FD::CPPTYPE_UINT32: {
        const auto v = static_cast<uint32_t>(std::clamp<int64_t>(
            NewInt(rep ? r->GetRepeatedUInt32(*m, f, k) : r->GetUInt32(*m, f)), 0, UINT32_MAX));
        rep ? r->SetRepeatedUInt32(m, f, k, v) : r->SetUInt32(m, f, v);
        break;
      }
      case FD::CPPTYPE_UINT64: {  // seeds: any value is fine, so a fresh one half the time
        const uint64_t old = rep ? r->GetRepeatedUInt64(*m, f, k) : r->GetUInt64(*m, f);
        const uint64_t v = OneIn(2) ? std::uniform_int_distribution<uint64_t>()(rng_)
                                    : static_cast<uint64_t>(std::max<int64_t>(0, NewInt(static_cast<int64_t>(old >> 1))));
        rep ? r->SetRepeatedUInt64(m, f, k, v) : r->SetUInt64(m, f, v);
        break;
      }
      case FD::CPPTYPE_BOOL: {
        const bool v = !(rep ? r->GetRepeatedBool(*m, f, k) : r->GetBool(*m, f));
        rep ? r->SetRepeatedBool(m, f, k, v) : r->SetBool(m, f, v);
        break;
      }
      case FD::CPPTYPE_ENUM: {
        const google::protobuf::EnumDescriptor* e = f->enum_type();
        const google::protobuf::EnumValueDescriptor* v = e->value(static_cast<int>(Below(e->value_count())));
        rep ? r->SetRepeatedEnum(m, f, k, v) : r->SetEnum(m, f, v);
        break;
      }
      default: break;
    }
  }

  std::minstd_rand rng_;
  std::vector<Slot> slots_;
};

}  // namespace

extern "C" size_t LLVMFuzzerMutate(uint8_t* data, size_t size, size_t max_size);

extern "C" size_t LLVMFuzzerCustomMutator(uint8_t* data, size_t size, size_t max_size,
                                          unsigned int seed) {
  std::minstd_rand rng(seed);
  absl::StatusOr<dolsim::v1::ExperimentSpec> parsed =
      dolsim::spec::ParseSpecJson(std::string_view(reinterpret_cast<const char*>(data), size));
  if (!parsed.ok() || rng() % 8 == 0) return LLVMFuzzerMutate(data, size, max_size);
  SpecMutator mutator(static_cast<unsigned>(rng()));
  std::string json;
  for (int attempt = 0; attempt < 6; ++attempt) {
    dolsim::v1::ExperimentSpec spec = *parsed;
    const int changes = 1 + static_cast<int>(rng() % 3);
    for (int i = 0; i < changes; ++i) mutator.Mutate(&spec);
    json = dolsim::spec::CanonicalSpecJson(spec);
    if (Runnable(spec)) break;
  }
  if (json.size() > max_size) return LLVMFuzzerMutate(data, size, max_size);
  std::memcpy(data, json.data(), json.size());
  return json.size();
}

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  std::atexit([] {
    std::fprintf(stderr, "engine runs: %lld foraging, %lld SANET, of %lld inputs (%.1f %%)\n",
                 static_cast<long long>(foraging_runs), static_cast<long long>(sanet_runs),
                 static_cast<long long>(inputs),
                 inputs ? 100.0 * static_cast<double>(foraging_runs + sanet_runs) / static_cast<double>(inputs) : 0.0);
  });
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace spec = dolsim::spec;
  ++inputs;
  absl::StatusOr<dolsim::v1::ExperimentSpec> parsed =
      spec::ParseSpecJson(std::string_view(reinterpret_cast<const char*>(data), size));
  if (!parsed.ok() || !spec::ValidateSpec(*parsed).ok() ||
      !spec::CheckCost(*parsed, spec::CostLimits{}).ok()) {
    return 0;
  }
  if (spec::EstimateCost(*parsed).runs > kMaxFuzzRuns) return 0;
  const std::vector<spec::RunPlan> plans = spec::ExpandRuns(*parsed);
  FUZZ_CHECK(!plans.empty(), "no plans");
  const spec::RunPlan& plan = plans[parsed->seed() % plans.size()];
  if (parsed->has_sanet()) {
    RunSanetPlan(*parsed, plan);
  } else {
    RunForagingPlan(*parsed, plan);
  }
  return 0;
}
