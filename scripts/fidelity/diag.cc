// Diagnostic driver for the sensitivity experiments of docs/fidelity.md. It runs the engine
// directly (no storage) and prints one TSV row per run with what `dolsim sim` does not report:
// the mean number of prey in the arena and of robots out of the nest over a window [w0, w1], the
// time spent in GiveUp, in Retrieve and in Deposit (summed over the group), the mean search time
// of successes and every robot's final T_l (1/P_l).
//   build:  scripts/fidelity/build.sh            -> build/fidelity-diag
//   run:    build/fidelity-diag key=value ...     (fit.py / fig415.py read the TSV)
// Keys: robot=MINDSBOT|SBOT fidelity=PLANAR|WHEELED policies=VD,AL,LI,AO,FD groups=2,4,6
//   densities=0.005,0.01,0.02 instances=8 inst0=0 duration=3600 seed=777 w0=1000 w1=(end)
//   change_at=S change_to=D (one density change); robot/arena/policy overrides: speed range scan
//   grip_angle sense_angle timeout deposit nest rest_in_world=0|1 spread_rest=0|1 back_turn=RAD back_angle=RAD
//   back_bumper_search=0|1 prey_min_r prey_max_r
//   tmax al_task=search|trip.
//   mode=lone trials=N: a lone robot's find-time distribution (MeasureLoneFindTime).
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <vector>
#include <algorithm>

#include "dolsim/foraging/foraging_run.h"
#include "dolsim/foraging/prey_schedule.h"
#include "dolsim/core/random.h"
#include "dolsim/foraging/calibration.h"
#include "dolsim/ode/ode_thread.h"

using namespace dolsim::foraging;

struct Sink : RunSink {
  std::vector<StateTransition> tr;
  std::vector<PlChange> pl;
  void OnPlChanges(std::span<const PlChange> c) override { pl.insert(pl.end(), c.begin(), c.end()); }
  void OnStateTransitions(std::span<const StateTransition> t) override {
    tr.insert(tr.end(), t.begin(), t.end());
  }
};

static uint64_t Fnv(const std::string& s) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

static std::vector<double> List(const std::string& s) {
  std::vector<double> v;
  size_t p = 0;
  while (p < s.size()) {
    size_t q = s.find(',', p);
    if (q == std::string::npos) q = s.size();
    v.push_back(std::atof(s.substr(p, q - p).c_str()));
    p = q + 1;
  }
  return v;
}

int main(int argc, char** argv) {
  std::map<std::string, std::string> kv;
  for (int i = 1; i < argc; ++i) {
    const char* e = std::strchr(argv[i], '=');
    if (!e) { std::fprintf(stderr, "bad arg %s\n", argv[i]); return 2; }
    kv[std::string(argv[i], static_cast<size_t>(e - argv[i]))] = e + 1;
  }
  auto get = [&](const char* k, const char* def) { return kv.count(k) ? kv[k] : std::string(def); };
  const std::string robot = get("robot", "MINDSBOT");
  std::vector<std::string> policies;
  {
    std::string s = get("policies", "VD,AL,LI");
    size_t p = 0;
    while (p < s.size()) {
      size_t q = s.find(',', p);
      if (q == std::string::npos) q = s.size();
      policies.push_back(s.substr(p, q - p));
      p = q + 1;
    }
  }
  const auto groups = List(get("groups", "2,4,6"));
  const auto dens = List(get("densities", "0.005,0.01,0.02"));
  const int instances = std::atoi(get("instances", "8").c_str());
  const int inst0 = std::atoi(get("inst0", "0").c_str());
  const double duration = std::atof(get("duration", "3600").c_str());
  const double w0 = std::atof(get("w0", "1000").c_str());
  const double w1 = std::atof(get("w1", "1e18").c_str());
  const uint64_t seed = std::strtoull(get("seed", "777").c_str(), nullptr, 10);
  const double change_at = std::atof(get("change_at", "0").c_str());
  const double change_to = std::atof(get("change_to", "0").c_str());

  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  if (get("mode", "") == "lone") {
    ForagingRunConfig c;
    c.robot = DefaultRobotModel(robot == "SBOT" ? RobotKind::kSBot : RobotKind::kMindSBot);
    if (kv.count("speed")) c.robot.max_speed_mps = std::atof(kv["speed"].c_str());
    if (kv.count("range")) c.robot.prey_sense_range_m = std::atof(kv["range"].c_str());
    if (kv.count("scan")) c.robot.scan_rate_per_s = std::atof(kv["scan"].c_str());
    if (kv.count("grip_angle")) c.robot.grip_half_angle_rad = std::atof(kv["grip_angle"].c_str());
    if (kv.count("sense_angle")) c.robot.prey_sense_half_angle_rad = std::atof(kv["sense_angle"].c_str());
    if (kv.count("back_bumper_search")) c.robot.back_bumper_in_search = kv["back_bumper_search"] == "1";
    auto st = MeasureLoneFindTime(c, std::atoi(get("trials", "200").c_str()), seed, 4000);
    std::vector<double> t = st.times_s;
    std::sort(t.begin(), t.end());
    double sum = 0; int fin = 0;
    for (double x : t) if (std::isfinite(x)) { sum += x; ++fin; }
    auto q = [&](double f) { return t[static_cast<size_t>(f * (t.size() - 1))]; };
    int below = 0; for (double x : t) if (x <= 228) ++below;
    std::printf("median %.1f q10 %.1f q25 %.1f q75 %.1f q90 %.1f mean(found) %.1f found %d/%zu frac<=228 %.2f\n",
                st.median_s, q(0.1), q(0.25), q(0.75), q(0.9), sum / fin, fin, t.size(), below / double(t.size()));
    return 0;
  }
  std::printf("policy\tG\tD\tinst\teff\tret\tapp\tduty\tprey_mean\tactive_mean\tfails\tsucc_search_mean\tfinal_tl\tgiveup_s\tretrieve_s\tdeposit_s\n");
  for (const auto& pol : policies) {
    for (double g : groups) {
      for (double d : dens) {
        for (int k = inst0; k < inst0 + instances; ++k) {
          ForagingRunConfig c;
          c.robot = DefaultRobotModel(robot == "SBOT" ? RobotKind::kSBot : RobotKind::kMindSBot);
          c.fidelity = get("fidelity", "PLANAR") == "WHEELED" ? Fidelity::kWheeled : Fidelity::kPlanar;
          c.group_size = static_cast<int>(g);
          c.density = d;
          if (change_at > 0) c.density_changes.push_back({change_at, change_to});
          c.duration_s = duration;
          c.instance_seed = dolsim::MixSeed({seed, 11, static_cast<uint64_t>(k)});
          c.run_seed = dolsim::MixSeed({seed, 22, static_cast<uint64_t>(k), static_cast<uint64_t>(g),
                                        static_cast<uint64_t>(d * 1e6), Fnv(pol)});
          if (pol == "VD") c.policy.kind = PolicyKind::kVariableDelta;
          else if (pol == "AL") c.policy.kind = PolicyKind::kAlliance;
          else if (pol == "LI") c.policy.kind = PolicyKind::kLi;
          else if (pol == "AO") c.policy.kind = PolicyKind::kAlwaysOut;
          else if (pol == "FD") c.policy.kind = PolicyKind::kFixedDelta;
          // overrides
          if (kv.count("speed")) c.robot.max_speed_mps = std::atof(kv["speed"].c_str());
          if (kv.count("range")) c.robot.prey_sense_range_m = std::atof(kv["range"].c_str());
          if (kv.count("scan")) c.robot.scan_rate_per_s = std::atof(kv["scan"].c_str());
          if (kv.count("grip_angle")) c.robot.grip_half_angle_rad = std::atof(kv["grip_angle"].c_str());
          if (kv.count("sense_angle")) c.robot.prey_sense_half_angle_rad = std::atof(kv["sense_angle"].c_str());
          if (get("al_task", "search") == "trip") c.policy.alliance.task_time = AllianceTaskTime::kTripTime;
          if (kv.count("timeout")) c.robot.search_timeout_s = std::atof(kv["timeout"].c_str());
          if (kv.count("deposit")) c.robot.deposit_time_s = std::atof(kv["deposit"].c_str());
          if (kv.count("nest")) c.arena.nest_radius_m = std::atof(kv["nest"].c_str());
          if (kv.count("rest_in_world")) c.arena.resting_robots_in_world = kv["rest_in_world"] == "1";
          if (kv.count("spread_rest")) c.arena.spread_rest_points = kv["spread_rest"] == "1";
          if (kv.count("back_turn")) c.robot.avoid_back_turn_rad = std::atof(kv["back_turn"].c_str());
          if (kv.count("back_bumper_search")) c.robot.back_bumper_in_search = kv["back_bumper_search"] == "1";
          if (kv.count("back_angle")) c.robot.proximity_back_half_angle_rad = std::atof(kv["back_angle"].c_str());
          if (kv.count("prey_min_r")) c.arena.prey_min_r_m = std::atof(kv["prey_min_r"].c_str());
          if (kv.count("prey_max_r")) c.arena.prey_max_r_m = std::atof(kv["prey_max_r"].c_str());
          if (kv.count("tmax")) c.policy.alliance.t_max_s = std::atof(kv["tmax"].c_str());
          Sink sink;
          RunResult r = RunForaging(c, &sink);
          // prey present over [w0, min(w1,duration)]
          const auto sched = MakePreySchedule(c.instance_seed, c.density, c.density_changes,
                                              c.duration_s, c.arena);
          std::vector<double> ret_t;
          std::vector<int> st(c.group_size, 0);
          double active_int = 0, last_t = 0;
          int active = 0;
          const double a = w0, b = std::min(w1, duration);
          std::vector<double> succ_search;
          std::vector<double> search_start(c.group_size, 0);
          std::vector<double> gu_start(c.group_size, -1);
          std::vector<double> entered(c.group_size, 0);  // time the robot entered its state
          double giveup_time = 0, retrieve_time = 0, deposit_time = 0;
          auto acc = [&](double t) {
            const double lo = std::max(a, last_t), hi = std::min(b, t);
            if (hi > lo) active_int += active * (hi - lo);
            last_t = t;
          };
          for (const auto& x : sink.tr) {
            acc(x.t_s);
            const bool was = x.from != RobotState::kRest, now = x.to != RobotState::kRest;
            active += (now ? 1 : 0) - (was ? 1 : 0);
            if (x.to == RobotState::kSearch) search_start[x.robot] = x.t_s;
            if (x.to == RobotState::kGiveUp) gu_start[x.robot] = x.t_s;
            if (x.from == RobotState::kGiveUp) giveup_time += x.t_s - gu_start[x.robot];
            if (x.from == RobotState::kRetrieve) retrieve_time += x.t_s - entered[x.robot];
            if (x.from == RobotState::kDeposit) deposit_time += x.t_s - entered[x.robot];
            entered[x.robot] = x.t_s;
            if (x.from == RobotState::kSearch && x.to == RobotState::kRetrieve)
              succ_search.push_back(x.t_s - search_start[x.robot]);
            if (x.from == RobotState::kDeposit && x.to == RobotState::kRest) ret_t.push_back(x.t_s);
          }
          acc(duration);
          // integral of appeared - retrieved over [a,b]
          double prey_int = 0;
          {
            std::vector<std::pair<double, int>> ev;
            for (auto& p : sched) ev.push_back({p.t_s, +1});
            for (double t : ret_t) ev.push_back({t, -1});
            std::sort(ev.begin(), ev.end());
            int n = 0;
            double lt = 0;
            for (auto& e : ev) {
              const double lo = std::max(a, lt), hi = std::min(b, e.first);
              if (hi > lo) prey_int += n * (hi - lo);
              n += e.second;
              lt = e.first;
            }
            const double lo = std::max(a, lt), hi = b;
            if (hi > lo) prey_int += n * (hi - lo);
          }
          int fails = 0;
          std::string tls;
          for (auto& rr : r.robots) {
            fails += rr.failures;
            char buf[32];
            std::snprintf(buf, sizeof buf, "%s%.1f", tls.empty() ? "" : ",", rr.final_mean_rest_s);
            tls += buf;
          }
          double ssm = 0;
          for (double s : succ_search) ssm += s;
          if (!succ_search.empty()) ssm /= succ_search.size();
          std::printf("%s\t%d\t%g\t%d\t%.6g\t%d\t%d\t%.1f\t%.3f\t%.3f\t%d\t%.1f\t%s\t%.1f\t%.1f\t%.1f\n",
                      pol.c_str(),
                      c.group_size, d, k, r.efficiency, r.prey_retrieved, r.prey_appeared,
                      r.group_duty_time_s, prey_int / (b - a), active_int / (b - a), fails, ssm,
                      tls.c_str(), giveup_time, retrieve_time, deposit_time);
          std::fflush(stdout);
        }
      }
    }
  }
  dolsim::ode::ThreadCleanup();
  return 0;
}
