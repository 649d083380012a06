// The arena's geometry as a function of the group: how many robots the nest holds, and the arena
// scaled so that a group of any size meets the robot density of the thesis's set-up at G = 8
// (docs/model.md, "Large groups"). Pure arithmetic, no ODE: spec validation and the adapter use it.
#pragma once

#include "dolsim/foraging/foraging_config.h"

namespace dolsim::foraging {

// The group size whose robot density a scaled arena keeps: the thesis's largest s-bot group in
// Sec. 4.8 (G = 1..8 in the 2.40 m arena).
inline constexpr int kArenaReferenceGroupSize = 8;

// The most robots a run may have, whatever the arena: bounds the physics, the trace sizes (robot
// ids in the stored traces) and the cost estimate. Whether they fit is NestCapacity's.
inline constexpr int kMaxRobotsPerRun = 200;

// Centre-to-centre spacing of robots resting side by side, in robot radii: 10 % clearance, the
// pitch the resting points of ForagingSimulation::StartPoses use.
inline constexpr double kRestPitchRadii = 2.2;

// Robots that fit resting in the nest disk of radius N_T: its area over the area of one robot's
// cell in a hexagonal packing at kRestPitchRadii, floor(pi N_T^2 / ((sqrt(3) / 2) (2.2 r)^2)),
// r = robot.body_radius_m (the MindS-bot's 0.20 x 0.16 m box has about the area of its 0.10 m
// disk). The thesis's nest (N_T = 0.30 m) holds 20 s-bots (r = 0.058 m) and 6 MindS-bots
// (r = 0.10 m), the thesis's largest groups of each.
int NestCapacity(const ArenaParams& arena, const RobotModel& robot);

// The linear factor of scaleArenaWithGroup: s = sqrt(G / 8) for G > 8, else 1 (groups up to 8
// keep the thesis's arena; s = 1 exactly at G = 8).
double ArenaScaleForGroup(int group_size);

// `arena` with every length of the layout multiplied by ArenaScaleForGroup(group_size): the wall
// radius, the nest radius N_T and both radii of the prey annulus. Areas grow by s^2 = G / 8, so
// robots per square metre of the nest, of the foraging area (arena minus nest) and of the prey
// annulus equal those of 8 robots in `arena`. Robot and prey bodies keep their size; the prey
// density D keeps its meaning (the probability per second that a prey appears anywhere in the
// annulus), so prey per second per square metre fall as 8 / G.
ArenaParams ScaleArenaForGroup(const ArenaParams& arena, int group_size);

}  // namespace dolsim::foraging
