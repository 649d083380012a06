// Help requests (thesis Sec. 6.6.2, Figs. 6.1-6.4), task T4: a mote with a pending help event
// floods a request and waits for a robot; a robot buffers the requests it hears, picks a
// destination by P(d) ~ h_d^exponent, asks the mote, and travels hop by hop along the T4 routes
// (Eq. 6.6 with r = 1/h) while sending keep-alives, until it reaches the mote or gives up. The
// robots drive in the ODE robot world (robot_world.h), stepped as a periodic event while any moves.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "sanet/robot_world.h"
#include "sanet/sanet_context.h"

namespace dolsim::sanet {

class AntHocNet;
class TaskAllocation;

enum class MoteHelpState : uint8_t { kIdle, kRequestSent, kWaitingForRobot };
enum class RobotHelpState : uint8_t {
  kIdle, kAskDestination, kFindNextHop, kRequestNextHop, kGoToNextHop, kGoToDestination
};

class HelpProtocol {
 public:
  explicit HelpProtocol(SanetContext& ctx) : ctx_(ctx) {}
  ~HelpProtocol();
  // Builds the robot world with the robots at their start positions (ctx.pos).
  void Init(AntHocNet* net, TaskAllocation* tasks);

  void RaiseHelp(int mote);        // a help event now (also the kEvHelpEvent handler)
  void BeginMoteHelp(int mote);    // T4 selected by a mote (Fig. 6.1 "start")
  void BeginRobotHelp(int robot);  // T4 selected by a robot (Fig. 6.2 "start", "select destination")
  void OnMessage(int node, PacketId pkt);  // a help message delivered to node

  // Events.
  void OnMoteTimer(int mote);
  void OnRobotTimer(int robot);
  void OnRobotTrav(int robot);
  void OnRobotControl(int robot);
  void OnKeepAlive(int robot);
  void OnPhysics();

  const std::vector<HelpRecord>& help() const { return help_; }
  MoteHelpState mote_state(int mote) const { return motes_[mote].state; }
  RobotHelpState robot_state(int robot) const { return robot_at(robot).state; }
  int help_msgs_received(int node, HelpMsg kind) const {
    return help_rx_[node][static_cast<int>(kind)];
  }
  uint64_t physics_steps() const { return world_ ? world_->steps() : 0; }

 private:
  struct BufferEntry {
    int32_t help_id = -1;
    SimTime heard = -1;
    int16_t hops = 0;
  };
  struct Mote {  // Fig. 6.1
    std::vector<int32_t> pending_help;  // indices into help_, oldest first
    MoteHelpState state = MoteHelpState::kIdle;
    int broadcasts = 0;
    int assigned_robot = -1;
    int32_t active_help = -1;
    EventHandle timer;
  };
  struct Robot {  // Fig. 6.2
    std::vector<BufferEntry> buffer;  // indexed by mote
    RobotHelpState state = RobotHelpState::kIdle;
    int help_dest = -1;
    int32_t help_id = -1;
    int next_hop = -1;
    int retries = 0;
    bool appr_sent = false;
    bool assigned = false;
    EventHandle timer, trav_timer, control_timer, keepalive_timer;
    std::vector<int16_t> invalidated;  // hops this trip invalidated (restored at the end)
  };
  // Robots by agent id (motes .. agents-1).
  Robot& robot_at(int robot) { return robots_[robot - ctx_.motes]; }
  const Robot& robot_at(int robot) const { return robots_[robot - ctx_.motes]; }

  void SendHelpMsg(int from, int to, HelpMsg kind, bool ra, bool ma, bool a, int32_t help_id);
  void FloodHelpRequest(int mote);
  void MoteOnHelpMsg(int mote, PacketId pkt);
  void MoteEndHelp(int mote);
  void RobotOnHelpMsg(int robot, PacketId pkt);
  void RobotFindNextHop(int robot);
  void RobotRequestNextHop(int robot);
  void RobotFail(int robot, bool notify_mote);
  void RobotEndHelp(int robot);
  void InvalidateHop(int robot, int hop, bool only_valid);
  void DriveTo(int robot, int target);
  void EnsurePhysics();

  SanetContext& ctx_;
  AntHocNet* net_ = nullptr;
  TaskAllocation* tasks_ = nullptr;
  std::unique_ptr<RobotWorld> world_;
  std::vector<Mote> motes_;
  std::vector<Robot> robots_;
  std::vector<HelpRecord> help_;
  std::vector<std::array<int, kNumHelpMsgs>> help_rx_;  // per node, by kind
  std::vector<double> dest_weights_;  // scratch of the destination choice
  bool physics_scheduled_ = false;
  SimTime physics_dt_ = 0, control_dt_ = 0;
};

}  // namespace dolsim::sanet
