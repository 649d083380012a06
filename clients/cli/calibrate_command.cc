// dolsim calibrate --robot SBOT|MINDSBOT [--physics PLANAR|WHEELED] [--trials N] [--fit]
//                  [--solver-iterations N]
// Measures a lone robot's median time to find one prey (Sec. 4.7.1: the search timeouts are these
// medians) and ALLIANCE's min_delay (Sec. 5.4.1). --fit bisects the prey sensing range until the
// median equals the robot's search timeout. --solver-iterations sets timing.solverIterations (the
// QuickStep iterations), so the calibration can be measured at another count than the default.
#include <cstdio>
#include <map>
#include <string>

#include "commands.h"
#include "dolsim/foraging/calibration.h"
#include "dolsim/foraging/foraging_run.h"
#include "dolsim/ode/ode_thread.h"
#include "dolsim/spec/params.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::cli {
namespace {

struct CalibrateOptions {
  std::string robot = "SBOT";
  std::string physics = "PLANAR";
  int trials = 1000;
  uint64_t seed = 1;
  bool fit = false;
  int iterations = 14;
  bool json = false;
  double range = -1;  // < 0: the model's default
  int solver_iterations = dolsim::foraging::ForagingRunConfig{}.solver_iterations;
};

// timing.solverIterations's declaration (proto/dolsim/v1/spec.proto): the flag takes the range a
// spec's override does.
const dolsim::spec::ParamInfo& SolverIterationsParam() {
  static const dolsim::spec::ParamInfo info = *dolsim::spec::ParamOf(
      *dolsim::v1::SimulationTiming::descriptor()->FindFieldByName("solver_iterations"));
  return info;
}

int RunCalibrate(const CalibrateOptions& o) {
  using namespace dolsim::foraging;
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  ForagingRunConfig c;
  c.robot = DefaultRobotModel(o.robot == "MINDSBOT" ? RobotKind::kMindSBot : RobotKind::kSBot);
  c.fidelity = o.physics == "WHEELED" ? Fidelity::kWheeled : Fidelity::kPlanar;
  if (o.range >= 0) c.robot.prey_sense_range_m = o.range;
  c.solver_iterations = o.solver_iterations;
  const double target = c.robot.search_timeout_s;
  if (o.fit) {
    c.robot.prey_sense_range_m = CalibrateSenseRange(c, target, o.trials, o.seed, 0.5, o.iterations);
  }
  const FindTimeStats stats = MeasureLoneFindTime(c, o.trials, o.seed + 1);
  const double min_delay = MeasureMinDelay(c, 50, o.seed + 2);
  if (o.json) {
    std::printf(
        "{\"robot\":\"%s\",\"physics\":\"%s\",\"prey_sense_range_m\":%.4f,\"trials\":%d,"
        "\"found\":%d,\"median_find_s\":%.2f,\"median_ci95_s\":[%.2f,%.2f],\"target_s\":%.1f,"
        "\"min_delay_s\":%.2f,\"solver_iterations\":%d}\n",
        o.robot.c_str(), o.physics.c_str(), c.robot.prey_sense_range_m, stats.trials, stats.found,
        stats.median_s, stats.median_ci_low_s, stats.median_ci_high_s, target, min_delay,
        c.solver_iterations);
  } else {
    std::printf("robot %s, physics %s, prey sensing range %.4f m, %d solver iterations\n",
                o.robot.c_str(), o.physics.c_str(), c.robot.prey_sense_range_m,
                c.solver_iterations);
    std::printf("lone robot, one prey: median find time %.1f s (95%% CI %.1f-%.1f) over %d trials "
                "(%d found), target T_L = %.1f s\n",
                stats.median_s, stats.median_ci_low_s, stats.median_ci_high_s, stats.trials,
                stats.found, target);
    std::printf("ALLIANCE min_delay (prey just outside the nest): %.2f s\n", min_delay);
  }
  dolsim::ode::ThreadCleanup();
  return kExitOk;
}

}  // namespace

Command AddCalibrateCommand(CLI::App& app) {
  auto o = std::make_shared<CalibrateOptions>();
  CLI::App* sub = app.add_subcommand(
      "calibrate", "Measure a lone robot's median time to find one prey (Sec. 4.7.1)");
  sub->add_option("--robot", o->robot, "robot model")
      ->check(CLI::IsMember({"SBOT", "MINDSBOT"}))
      ->capture_default_str();
  sub->add_option("--physics", o->physics, "fidelity level")
      ->check(CLI::IsMember({"PLANAR", "WHEELED"}))
      ->capture_default_str();
  sub->add_option("--trials", o->trials, "trials per measurement")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  sub->add_option("--seed", o->seed, "seed")->capture_default_str();
  sub->add_option("--range", o->range, "prey sensing range to test (m)")
      ->check(CLI::Range(0.0, 2.0));
  sub->add_flag("--fit", o->fit, "bisect the prey sensing range to match the search timeout");
  sub->add_option("--iterations", o->iterations, "bisection steps of --fit")
      ->check(CLI::Range(1, 60))
      ->capture_default_str();
  const dolsim::spec::ParamInfo& iterations = SolverIterationsParam();
  sub->add_option("--solver-iterations", o->solver_iterations,
                  "QuickStep iterations per physics step (timing.solverIterations)")
      ->check(CLI::Range(static_cast<int>(iterations.range.lo),
                         static_cast<int>(iterations.range.hi)))
      ->capture_default_str();
  sub->add_flag("--json", o->json, "print one JSON object");
  return {sub, [o] { return RunCalibrate(*o); }};
}

}  // namespace dolsim::cli
