// Default robot models (Tables 4.1, 4.2). Dimensions follow the real robots; parameters the thesis
// does not give were chosen and are documented in docs/robots.md. The prey sensing ranges are the
// calibrated values (docs/calibration.md): with them a lone robot's median time to find one prey
// equals the search timeout the thesis derived that way (Sec. 4.7.1).
#include "dolsim/foraging/foraging_config.h"

namespace dolsim::foraging {

RobotModel DefaultRobotModel(RobotKind kind) {
  RobotModel m;  // the struct defaults describe the s-bot
  m.kind = kind;
  if (kind == RobotKind::kSBot) {
    m.body_radius_m = 0.058;
    m.body_height_m = 0.10;
    m.body_mass_kg = 0.66;
    m.max_speed_mps = 0.15;
    m.wheel_base_m = 0.09;
    m.wheel_radius_m = 0.022;
    m.prey_sense_range_m = 0.0974;            // omnidirectional camera (calibrated)
    m.prey_sense_half_angle_rad = 3.14159265358979;
    m.obstacles_by_contact = false;           // IR proximity ring
    m.proximity_range_m = 0.04;
    m.grip_distance_m = 0.015;
    m.gripper_delay_s = 0.5;
    m.deposit_time_s = 0.5;
    m.search_timeout_s = 71.2;
    m.scan_rate_per_s = 0.0;
  } else {
    m.body_radius_m = 0.10;                   // a Lego robot about 20 cm long
    m.body_height_m = 0.12;
    m.body_mass_kg = 0.9;
    m.max_speed_mps = 0.12;                   // "about 12 cm/sec" (Sec. 3.1)
    m.wheel_base_m = 0.14;
    m.wheel_radius_m = 0.025;
    m.prey_sense_range_m = 0.0845;            // front light sensor (calibrated)
    m.prey_sense_half_angle_rad = 0.35;
    m.obstacles_by_contact = true;            // front and back bumpers
    m.proximity_range_m = 0.0;
    m.grip_distance_m = 0.01;
    m.grip_half_angle_rad = 0.5;
    m.gripper_delay_s = 1.0;                  // the arms take time to close (Sec. 3.2.1)
    m.deposit_time_s = 4.0;                   // turn 90 deg, open, realign (LeavePrey)
    m.search_timeout_s = 228.0;
    m.scan_rate_per_s = 1.0 / 30.0;           // random stop-and-turn scans
    // Six hinged wheels in WHEELED: with driven contacts its ALLIANCE retrieved no longer
    // significantly fewer prey than Li (Sec. 5.6; p = 0.13 over 12 instances, docs/performance.md).
    m.wheeled_drive = WheeledDrive::kHingedWheels;
  }
  return m;
}

double DefaultPhysicsStepS(Fidelity fidelity) { return fidelity == Fidelity::kPlanar ? 0.1 / 3 : 0.02; }

double DefaultAllianceMinDelayS(RobotKind kind) {
  // Medians of 50 trials of `dolsim calibrate` (PLANAR); docs/calibration.md.
  return kind == RobotKind::kSBot ? 1.9 : 6.3;  // s-bot 1.90 s, MindS-bot 6.3 s
}

}  // namespace dolsim::foraging
