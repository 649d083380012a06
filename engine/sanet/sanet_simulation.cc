#include "sanet/sanet_simulation.h"

#include <cmath>

namespace dolsim::sanet {
namespace {

constexpr double kPi = 3.14159265358979323846;

}  // namespace

SanetSimulation::SanetSimulation(const SanetRunConfig& config, SanetScenario scenario)
    : ctx_(config, std::move(scenario)) {
  const SanetRunConfig& cfg = ctx_.cfg;
  const ScenarioConfig& sc = cfg.scenario;
  const double side = sc.area_side_m;
  // Placement (Sec. 6.7): motes on the jittered grid (instance stream), robots at the corners.
  std::vector<Vec2> motes = ctx_.scenario.motes, robots = ctx_.scenario.robots;
  if (motes.empty()) {
    const int n = sc.mote_grid_n;
    const double cell = side / n;
    for (int row = 0; row < n; ++row) {
      for (int col = 0; col < n; ++col) {
        const int m = row * n + col;
        Rng rng = Rng::Stream(cfg.instance_seed, 0x100000 + static_cast<uint64_t>(m));
        // Uniform in the disc of radius mote_jitter_m around the grid point.
        const double r = sc.mote_jitter_m * std::sqrt(rng.Uniform());
        const double a = 2 * kPi * rng.Uniform();
        motes.push_back(Vec2{(col + 0.5) * cell + r * std::cos(a), (row + 0.5) * cell + r * std::sin(a)});
      }
    }
  }
  if (robots.empty()) {
    const int per_corner = sc.robots / 4;
    const double in = sc.corner_inset_m;
    const Vec2 corners[4] = {{in, in}, {side - in, in}, {side - in, side - in}, {in, side - in}};
    const Vec2 along[4] = {{1, 0}, {0, 1}, {-1, 0}, {0, -1}};  // along the wall, inside the area
    for (int c = 0; c < 4; ++c) {
      for (int k = 0; k < per_corner; ++k) {
        robots.push_back(Vec2{corners[c].x + along[c].x * k * sc.corner_spacing_m,
                              corners[c].y + along[c].y * k * sc.corner_spacing_m});
      }
    }
  }
  ctx_.motes = static_cast<int>(motes.size());
  ctx_.robots = static_cast<int>(robots.size());
  ctx_.agents = ctx_.motes + ctx_.robots;
  ctx_.nodes = ctx_.agents + 1;
  ctx_.pos = motes;
  ctx_.pos.insert(ctx_.pos.end(), robots.begin(), robots.end());
  ctx_.pos.push_back(ctx_.scenario.base.value_or(Vec2{0, side}));
  ctx_.enabled.assign(static_cast<size_t>(ctx_.nodes), 1);
  for (int i = 0; i < ctx_.nodes; ++i) {
    ctx_.rng_task.push_back(Rng::Stream(cfg.run_seed, 0x1000 + static_cast<uint64_t>(i)));
    ctx_.rng_mac.push_back(Rng::Stream(cfg.run_seed, 0x2000 + static_cast<uint64_t>(i)));
    ctx_.rng_route.push_back(Rng::Stream(cfg.run_seed, 0x3000 + static_cast<uint64_t>(i)));
  }

  help_.Init(&net_, &tasks_);  // the robot world first, as before the split
  mac_.Init(&net_);
  net_.Init(&mac_, &filter_, &tasks_, &help_);
  filter_.Init(&tasks_);
  tasks_.Init(&net_, &help_);
  measurement_.Init(&tasks_);

  // Periodic network and application events (in this order: equal times fire by insertion).
  if (ctx_.scenario.hellos) {
    for (int i = 0; i < ctx_.nodes; ++i) {
      const double period = ctx_.is_robot(i) ? cfg.network.hello_period_robot_s
                                             : cfg.network.hello_period_mote_s;
      ctx_.kernel.ScheduleAt(FromSeconds(period * ctx_.rng_route[i].Uniform()), kEvHello, i);
    }
  }
  if (ctx_.scenario.base_hello) ctx_.kernel.ScheduleAt(0, kEvBaseHello, base());
  // Help events: each mote's unit-rate Poisson times (instance stream) scaled by 1/density, so
  // runs of one instance see the same events in the same order at every help density.
  if (ctx_.scenario.help_events && sc.help_density_per_s > 0) {
    for (int m = 0; m < ctx_.motes; ++m) {
      Rng rng = Rng::Stream(cfg.instance_seed, 0x200000 + static_cast<uint64_t>(m));
      double unit_t = 0;
      for (;;) {
        unit_t += -std::log(1.0 - rng.Uniform());
        const double t = unit_t / sc.help_density_per_s;
        if (t > cfg.duration_s) break;
        ctx_.kernel.ScheduleAt(FromSeconds(t), kEvHelpEvent, m);
      }
    }
  }
  if (cfg.measurement.entropy_period_s > 0) ctx_.kernel.ScheduleAt(0, kEvEntropy, -1, 0, 100);
  if (cfg.measurement.snapshot_period_s > 0) ctx_.kernel.ScheduleAt(0, kEvSnapshot, -1, 0, 100);
}

SanetSimulation::~SanetSimulation() = default;

bool SanetSimulation::RunUntil(double t_s, uint64_t max_events) {
  const SimTime until = FromSeconds(t_s);
  FiredEvent ev;
  for (uint64_t k = 0; k < max_events; ++k) {
    if (!ctx_.kernel.PopNext(until, &ev)) {
      ctx_.kernel.AdvanceTo(until);
      return false;
    }
    Dispatch(ev);
  }
  return true;
}

// The one dispatch: every event of the run, to the part that handles it.
void SanetSimulation::Dispatch(const FiredEvent& ev) {
  const int n = ev.node;
  switch (static_cast<EventKind>(ev.kind)) {
    case kEvMacAccess: mac_.OnAccess(n); break;
    case kEvTxEnd: mac_.OnTxEnd(n); break;
    case kEvMacDone: mac_.OnDone(n, ev.arg != 0); break;
    case kEvHello: net_.OnHelloEvent(n); break;
    case kEvBaseHello: net_.OnBaseHelloEvent(n); break;
    case kEvDiscoveryTimeout: net_.OnDiscoveryTimeout(n, ev.arg); break;
    case kEvTaskSelect: tasks_.OnSelectTask(n); break;
    case kEvStreamChunk: tasks_.OnStreamChunk(n); break;
    case kEvHelpEvent: help_.RaiseHelp(n); break;
    case kEvMoteTimer: help_.OnMoteTimer(n); break;
    case kEvRobotTimer: help_.OnRobotTimer(n); break;
    case kEvRobotTrav: help_.OnRobotTrav(n); break;
    case kEvRobotControl: help_.OnRobotControl(n); break;
    case kEvKeepAlive: help_.OnKeepAlive(n); break;
    case kEvPhysics: help_.OnPhysics(); break;
    case kEvEntropy: measurement_.OnEntropy(); break;
    case kEvSnapshot: measurement_.OnSnapshot(); break;
  }
}

}  // namespace dolsim::sanet
