// Where returning robots spend their GiveUp time when resting robots are bodies in the nest
// (docs/fidelity.md, "Where robots rest in the nest"). Three s-bot runs of 2400 s; prints the
// GiveUp robot-seconds, how much of it comes more than 20 s into a GiveUp ("stuck"), the lamp
// distance of GiveUp time, and where the stuck robots' nearest robot is.
//   build:  scripts/fidelity/build.sh            -> build/fidelity-nest-probe
//   run:    build/fidelity-nest-probe G D IN_WORLD(0|1) [BACK_HALF_ANGLE_RAD]
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <vector>
#include "dolsim/ode/ode_thread.h"
#include "foraging/simulation.h"
#include "dolsim/foraging/prey_schedule.h"
#include "dolsim/core/random.h"
using namespace dolsim::foraging;
int main(int argc, char** argv) {
  const int g = argc > 1 ? std::atoi(argv[1]) : 6;
  const double d = argc > 2 ? std::atof(argv[2]) : 0.005;
  const int world = argc > 3 ? std::atoi(argv[3]) : 1;
  dolsim::ode::GlobalInit(); dolsim::ode::ThreadInit();
  std::vector<double> hist(20, 0), nearest_state(6, 0);
  double near_hist[10][6] = {};
  double gu_ticks = 0, gu_inring = 0, stuck = 0;
  for (int inst = 0; inst < 3; ++inst) {
    ForagingRunConfig c;
    c.robot = DefaultRobotModel(RobotKind::kSBot);
    c.group_size = g; c.density = d; c.duration_s = 2400;
    c.instance_seed = 100 + inst; c.run_seed = 200 + inst;
    c.arena.resting_robots_in_world = world;
    if (argc > 4) c.robot.proximity_back_half_angle_rad = std::atof(argv[4]);
    c = ResolveDefaults(c);
    ForagingSimulation sim(c, MakePreySchedule(c.instance_seed, c.density, {}, c.duration_s, c.arena));
    std::vector<double> gu_since(g, -1);
    const long n = static_cast<long>(c.duration_s / c.control_step_s);
    for (long t = 0; t < n; ++t) {
      sim.Step();
      for (int i = 0; i < g; ++i) {
        if (sim.state(i) != RobotState::kGiveUp) { gu_since[i] = -1; continue; }
        if (gu_since[i] < 0) gu_since[i] = sim.time_s();
        const Pose2 p = sim.world().RobotPose(i);
        const double r = std::hypot(p.x, p.y);
        gu_ticks += 1;
        hist[std::min(19, static_cast<int>(r / 0.06))] += 1;
        if (sim.time_s() - gu_since[i] > 20) {
          stuck += 1;
          // nearest other robot and its state
          double best = 1e9; int bj = -1;
          for (int j = 0; j < g; ++j) if (j != i) {
            const Pose2 q = sim.world().RobotPose(j);
            const double e = std::hypot(q.x - p.x, q.y - p.y);
            if (e < best) { best = e; bj = j; }
          }
          if (bj >= 0) {
            const Pose2 q = sim.world().RobotPose(bj);
            double b = std::atan2(q.y - p.y, q.x - p.x) - p.heading;
            b = std::remainder(b, 2 * M_PI);
            const double from_rear = M_PI - std::abs(b);
            const int db = std::min(9, static_cast<int>((best - 0.116) / 0.02));
            const int ab = std::min(5, static_cast<int>(from_rear / (M_PI / 6)));
            if (db >= 0) near_hist[db][ab] += 1;
          }
          if (bj >= 0 && best < 0.2) nearest_state[static_cast<int>(sim.state(bj))] += 1;
          else nearest_state[5] += 1;
        }
      }
    }
  }
  std::printf("GiveUp robot-seconds %.0f; >20 s into GiveUp: %.0f (%.0f%%)\n", gu_ticks / 10, stuck / 10, 100 * stuck / gu_ticks);
  std::printf("lamp distance histogram (0.06 m bins) of GiveUp time:\n");
  for (int k = 0; k < 20; ++k) if (hist[k] > 0) std::printf("  %.2f-%.2f: %.3f\n", k * 0.06, (k + 1) * 0.06, hist[k] / gu_ticks);
  std::printf("stuck robots' nearest robot (<0.2 m) by state: ");
  const char* names[] = {"Rest", "Search", "Retrieve", "Deposit", "GiveUp", "none<0.2"};
  for (int k = 0; k < 6; ++k) std::printf("%s %.0f  ", names[k], nearest_state[k] / 10);
  std::printf("\n");
  std::printf("stuck: nearest robot's edge gap (rows, 2 cm bins) x angle from the rear (cols, 30 deg bins), robot-s\n");
  for (int i = 0; i < 10; ++i) { std::printf("  %2d-%2d cm:", 2 * i, 2 * i + 2); for (int j = 0; j < 6; ++j) std::printf(" %6.0f", near_hist[i][j] / 10); std::printf("\n"); }
}
