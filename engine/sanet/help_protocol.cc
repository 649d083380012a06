#include "sanet/help_protocol.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "sanet/anthocnet.h"
#include "sanet/task_allocation.h"

namespace dolsim::sanet {

HelpProtocol::~HelpProtocol() = default;

void HelpProtocol::Init(AntHocNet* net, TaskAllocation* tasks) {
  net_ = net;
  tasks_ = tasks;
  world_ = std::make_unique<RobotWorld>(ctx_.cfg.robot, ctx_.cfg.run_seed, ctx_.robots);
  for (int r = 0; r < ctx_.robots; ++r) {
    world_->Place(r, ctx_.pos[ctx_.motes + r].x, ctx_.pos[ctx_.motes + r].y);
  }
  physics_dt_ = FromSeconds(ctx_.cfg.robot.physics_step_s);
  control_dt_ = FromSeconds(ctx_.cfg.robot.control_period_s);
  motes_.resize(static_cast<size_t>(ctx_.motes));
  robots_.resize(static_cast<size_t>(ctx_.robots));
  for (Robot& r : robots_) r.buffer.assign(static_cast<size_t>(ctx_.motes), BufferEntry{});
  help_rx_.assign(static_cast<size_t>(ctx_.nodes), std::array<int, kNumHelpMsgs>{});
}

void HelpProtocol::RaiseHelp(int mote) {
  HelpRecord rec{mote, ctx_.now_s(), std::numeric_limits<double>::quiet_NaN(), -1};
  motes_[mote].pending_help.push_back(static_cast<int32_t>(help_.size()));
  help_.push_back(rec);
}

void HelpProtocol::SendHelpMsg(int from, int to, HelpMsg kind, bool ra, bool ma, bool a,
                               int32_t help_id) {
  const PacketId id = ctx_.pool.New();
  Packet& p = ctx_.P(id);
  p.type = PacketType::kHelpRequest;
  p.task = Task::kHelp;
  p.dest = static_cast<int16_t>(to);
  p.help = kind;
  p.ra = ra;
  p.ma = ma;
  p.a = a;
  p.help_id = help_id;
  p.hop_time_s = static_cast<float>(ctx_.cfg.app.rt_trav_s);
  p.bytes = ctx_.cfg.network.control_packet_bytes;
  ++ctx_.counter(PacketType::kHelpRequest).originated;
  net_->SendFromOrigin(from, id);
}

void HelpProtocol::OnMessage(int node, PacketId pkt) {
  ++help_rx_[node][static_cast<int>(ctx_.P(pkt).help)];
  if (ctx_.is_robot(node)) {
    RobotOnHelpMsg(node, pkt);
  } else {
    MoteOnHelpMsg(node, pkt);
  }
}

// ---------------------------------------------------------------------------------------------
// Motes (Figs. 6.1, 6.3, 6.4)

void HelpProtocol::BeginMoteHelp(int mote) {
  Mote& s = motes_[mote];
  if (s.pending_help.empty()) {
    tasks_->Reinforce(mote, Task::kHelp, false);
    tasks_->EndTask(mote);
    return;
  }
  tasks_->Reinforce(mote, Task::kHelp, true);
  s.active_help = s.pending_help.front();
  s.state = MoteHelpState::kRequestSent;
  s.broadcasts = 0;
  s.assigned_robot = -1;
  FloodHelpRequest(mote);
}

void HelpProtocol::FloodHelpRequest(int mote) {
  Mote& s = motes_[mote];
  ++s.broadcasts;
  const PacketId id = ctx_.pool.New();
  Packet& p = ctx_.P(id);
  p.type = PacketType::kHelpRequest;
  p.task = Task::kHelp;
  p.flood = true;
  p.origin = static_cast<int16_t>(mote);
  p.seq = net_->NextSeq(mote);
  p.help = HelpMsg::kRequest;
  p.help_id = s.active_help;
  p.bytes = ctx_.cfg.network.control_packet_bytes;
  ++ctx_.counter(PacketType::kHelpRequest).originated;
  net_->Transmit(mote, id, -1);
  ctx_.kernel.Cancel(s.timer);
  s.timer = ctx_.kernel.ScheduleIn(FromSeconds(ctx_.cfg.app.mt_req_s), kEvMoteTimer, mote);
}

void HelpProtocol::MoteEndHelp(int mote) {
  Mote& s = motes_[mote];
  ctx_.kernel.Cancel(s.timer);
  s.state = MoteHelpState::kIdle;
  s.assigned_robot = -1;
  s.active_help = -1;
  tasks_->EndTask(mote);
}

void HelpProtocol::OnMoteTimer(int mote) {
  Mote& s = motes_[mote];
  s.timer = EventHandle{};
  if (s.state == MoteHelpState::kRequestSent) {
    if (s.broadcasts <= ctx_.cfg.app.m_retr) {
      FloodHelpRequest(mote);  // MT_req without acceptance: broadcast again
    } else {
      MoteEndHelp(mote);  // gives up; tau_T4 unchanged; the request stays pending
    }
  } else if (s.state == MoteHelpState::kWaitingForRobot) {
    // The robot went silent for longer than its announced hop time: drop it (Fig. 6.4, top),
    // broadcast again and return to "request sent".
    SendHelpMsg(mote, s.assigned_robot, HelpMsg::kReply, false, false, false, s.active_help);
    s.assigned_robot = -1;
    s.state = MoteHelpState::kRequestSent;
    s.broadcasts = 0;
    FloodHelpRequest(mote);
  }
}

void HelpProtocol::MoteOnHelpMsg(int mote, PacketId id) {
  // What is needed of the message, by value: the replies below allocate packets.
  const Packet& pkt = ctx_.P(id);
  const HelpMsg kind = pkt.help;
  const int robot = pkt.origin;
  const int32_t help_id = pkt.help_id;
  const SimTime hop_time = FromSeconds(pkt.hop_time_s);
  Mote& s = motes_[mote];
  if (kind == HelpMsg::kRequest || kind == HelpMsg::kReply) return;
  const bool ours = s.state != MoteHelpState::kIdle && help_id == s.active_help;
  if (kind == HelpMsg::kProbe) {
    return;  // only the route discovery it caused matters
  }
  if (kind == HelpMsg::kAsk) {
    if (ours && s.state == MoteHelpState::kRequestSent) {
      s.state = MoteHelpState::kWaitingForRobot;
      s.assigned_robot = robot;
      SendHelpMsg(mote, robot, HelpMsg::kReply, false, true, false, s.active_help);
      ctx_.kernel.Cancel(s.timer);
      s.timer = ctx_.kernel.ScheduleIn(hop_time, kEvMoteTimer, mote);
    } else if (ours && s.assigned_robot == robot) {
      SendHelpMsg(mote, robot, HelpMsg::kReply, false, true, false, s.active_help);
      ctx_.kernel.Cancel(s.timer);
      s.timer = ctx_.kernel.ScheduleIn(hop_time, kEvMoteTimer, mote);
    } else {
      // Fulfilled, assigned to another robot, or the mote is busy: refuse (Fig. 6.4, middle).
      SendHelpMsg(mote, robot, HelpMsg::kReply, false, false, false, help_id);
    }
    return;
  }
  if (!ours || s.assigned_robot != robot) return;
  if (kind == HelpMsg::kKeepAlive) {
    ctx_.kernel.Cancel(s.timer);
    s.timer = ctx_.kernel.ScheduleIn(hop_time, kEvMoteTimer, mote);
  } else if (kind == HelpMsg::kGiveUp) {
    // Fig. 6.4, bottom: the robot gave up; broadcast again and return to "request sent".
    s.assigned_robot = -1;
    s.state = MoteHelpState::kRequestSent;
    s.broadcasts = 0;
    FloodHelpRequest(mote);
  } else if (kind == HelpMsg::kArrived) {
    HelpRecord& rec = help_[s.active_help];
    rec.served_s = ctx_.now_s();
    rec.robot = robot;
    auto& q = s.pending_help;
    q.erase(std::find(q.begin(), q.end(), s.active_help));
    MoteEndHelp(mote);
  }
}

// ---------------------------------------------------------------------------------------------
// Robots (Figs. 6.2-6.4)

void HelpProtocol::BeginRobotHelp(int robot) {
  Robot& s = robot_at(robot);
  const SimTime lifetime = FromSeconds(ctx_.cfg.app.help_buffer_lifetime_s);
  double total = 0;
  std::vector<double>& w = dest_weights_;
  w.assign(static_cast<size_t>(ctx_.motes), 0.0);
  for (int m = 0; m < ctx_.motes; ++m) {
    BufferEntry& e = s.buffer[m];
    if (e.help_id < 0) continue;
    if (ctx_.kernel.now() - e.heard > lifetime) {
      e.help_id = -1;
      continue;
    }
    double h = net_->ShortestRouteHops(robot, Task::kHelp, m);
    if (h == 0) h = std::max<int16_t>(1, e.hops);
    w[m] = std::pow(h, ctx_.cfg.app.help_dest_exponent);
    total += w[m];
  }
  if (total <= 0) {
    tasks_->Reinforce(robot, Task::kHelp, false);
    tasks_->EndTask(robot);
    return;
  }
  double u = ctx_.rng_task[robot].Uniform() * total;
  int dest = -1;
  for (int m = 0; m < ctx_.motes; ++m) {
    if (w[m] <= 0) continue;
    dest = m;
    if (u < w[m]) break;
    u -= w[m];
  }
  s.help_dest = dest;
  s.help_id = s.buffer[dest].help_id;
  s.state = RobotHelpState::kAskDestination;
  s.retries = 0;
  s.assigned = false;
  s.next_hop = -1;
  SendHelpMsg(robot, dest, HelpMsg::kAsk, true, false, false, s.help_id);
  s.timer = ctx_.kernel.ScheduleIn(FromSeconds(ctx_.cfg.app.rt_req_s), kEvRobotTimer, robot);
}

void HelpProtocol::RobotOnHelpMsg(int robot, PacketId id) {
  const Packet& pkt = ctx_.P(id);
  const HelpMsg kind = pkt.help;
  const int mote = pkt.origin;
  const int32_t help_id = pkt.help_id;
  const int hops = pkt.hops;
  const bool ma = pkt.ma;
  Robot& s = robot_at(robot);
  if (kind == HelpMsg::kRequest) {
    // Buffer it, reinforce T4 (Eq. 6.2 per incoming request) and probe the route to the mote.
    BufferEntry& e = s.buffer[mote];
    e.help_id = help_id;
    e.heard = ctx_.kernel.now();
    e.hops = static_cast<int16_t>(hops + 1);
    tasks_->Reinforce(robot, Task::kHelp, true);
    SendHelpMsg(robot, mote, HelpMsg::kProbe, false, false, false, help_id);
    return;
  }
  if (kind != HelpMsg::kReply || s.state == RobotHelpState::kIdle || mote != s.help_dest ||
      help_id != s.help_id) {
    return;
  }
  if (!ma) {
    s.buffer[mote].help_id = -1;
    RobotFail(robot, false);  // refused, or dropped by the mote
    return;
  }
  if (s.state == RobotHelpState::kAskDestination) {
    s.assigned = true;
    ctx_.kernel.Cancel(s.keepalive_timer);
    s.keepalive_timer = ctx_.kernel.ScheduleIn(FromSeconds(ctx_.cfg.app.keepalive_period_s),
                                               kEvKeepAlive, robot);
    RobotFindNextHop(robot);
  } else if (s.state == RobotHelpState::kRequestNextHop) {
    RobotFindNextHop(robot);
  }
}

void HelpProtocol::RobotFindNextHop(int robot) {
  Robot& s = robot_at(robot);
  ctx_.kernel.Cancel(s.timer);
  const int n = net_->ChooseNextHop(robot, Task::kHelp, s.help_dest, ctx_.cfg.network.beta_rout, true);
  if (n < 0) {
    if (s.state != RobotHelpState::kRequestNextHop) s.retries = 0;
    RobotRequestNextHop(robot);
    return;
  }
  s.next_hop = n;
  s.appr_sent = false;
  s.state = n == s.help_dest ? RobotHelpState::kGoToDestination : RobotHelpState::kGoToNextHop;
  ctx_.kernel.Cancel(s.trav_timer);
  s.trav_timer = ctx_.kernel.ScheduleIn(FromSeconds(ctx_.cfg.app.rt_trav_s), kEvRobotTrav, robot);
  if (!ctx_.kernel.IsPending(s.control_timer)) {
    s.control_timer = ctx_.kernel.ScheduleIn(0, kEvRobotControl, robot);
  }
}

void HelpProtocol::RobotRequestNextHop(int robot) {
  Robot& s = robot_at(robot);
  world_->Park(robot - ctx_.motes);
  s.state = RobotHelpState::kRequestNextHop;
  SendHelpMsg(robot, s.help_dest, HelpMsg::kAsk, true, false, false, s.help_id);
  s.timer = ctx_.kernel.ScheduleIn(FromSeconds(ctx_.cfg.app.rt_req_s), kEvRobotTimer, robot);
}

void HelpProtocol::OnRobotTimer(int robot) {
  Robot& s = robot_at(robot);
  s.timer = EventHandle{};
  if (s.state != RobotHelpState::kAskDestination && s.state != RobotHelpState::kRequestNextHop) {
    return;
  }
  if (s.retries >= ctx_.cfg.app.r_retr) {
    RobotFail(robot, s.assigned);
    return;
  }
  ++s.retries;
  SendHelpMsg(robot, s.help_dest, HelpMsg::kAsk, true, false, false, s.help_id);
  s.timer = ctx_.kernel.ScheduleIn(FromSeconds(ctx_.cfg.app.rt_req_s), kEvRobotTimer, robot);
}

void HelpProtocol::OnRobotTrav(int robot) {
  robot_at(robot).trav_timer = EventHandle{};
  RobotFail(robot, true);
}

void HelpProtocol::OnKeepAlive(int robot) {
  Robot& s = robot_at(robot);
  s.keepalive_timer = EventHandle{};
  if (s.assigned && s.state != RobotHelpState::kIdle) {
    SendHelpMsg(robot, s.help_dest, HelpMsg::kKeepAlive, false, false, false, s.help_id);
    s.keepalive_timer = ctx_.kernel.ScheduleIn(FromSeconds(ctx_.cfg.app.keepalive_period_s),
                                               kEvKeepAlive, robot);
  }
}

void HelpProtocol::DriveTo(int robot, int target) {
  const Vec2 me = ctx_.pos[robot], to = ctx_.pos[target];
  const double dx = to.x - me.x, dy = to.y - me.y;
  const double d = std::hypot(dx, dy);
  const double v = std::min(ctx_.cfg.robot.max_speed_mps, d);  // slows down over the last metre
  world_->SetVelocity(robot - ctx_.motes, d > 0 ? v * dx / d : 0, d > 0 ? v * dy / d : 0);
  EnsurePhysics();
}

void HelpProtocol::EnsurePhysics() {
  if (physics_scheduled_) return;
  physics_scheduled_ = true;
  // Aligned to the step grid, so the physics does not depend on when robots start moving.
  const SimTime now = ctx_.kernel.now();
  const SimTime next = (now / physics_dt_ + 1) * physics_dt_;
  ctx_.kernel.ScheduleAt(next, kEvPhysics, -1, 0, -10);
}

void HelpProtocol::OnPhysics() {
  physics_scheduled_ = false;
  world_->Step();
  for (int r = 0; r < ctx_.robots; ++r) {
    Vec2& p = ctx_.pos[ctx_.motes + r];
    if (world_->active(r)) world_->Position(r, &p.x, &p.y);
  }
  if (world_->any_active()) {
    physics_scheduled_ = true;
    ctx_.kernel.ScheduleIn(physics_dt_, kEvPhysics, -1, 0, -10);
  }
}

// Marks the hop invalid in the T4 table for the rest of this trip (only_valid: unless it already
// is); RobotEndHelp restores it.
void HelpProtocol::InvalidateHop(int robot, int hop, bool only_valid) {
  Robot& s = robot_at(robot);
  RouteTuple& r = net_->route(robot, Task::kHelp, s.help_dest, hop);
  if (r.present && (r.v || !only_valid)) {
    r.v = false;
    s.invalidated.push_back(static_cast<int16_t>(hop));
  }
}

// Drive controller (control_period_s): steer to the next hop, RD_appr / RD_reach (Fig. 6.2).
void HelpProtocol::OnRobotControl(int robot) {
  Robot& s = robot_at(robot);
  s.control_timer = EventHandle{};
  if (s.state != RobotHelpState::kGoToNextHop && s.state != RobotHelpState::kGoToDestination) {
    return;
  }
  const int target = s.next_hop;
  const Vec2 me = ctx_.pos[robot], to = ctx_.pos[target];
  const double d = std::hypot(to.x - me.x, to.y - me.y);
  if (s.state == RobotHelpState::kGoToNextHop && !s.appr_sent && d <= ctx_.cfg.app.rd_appr_m) {
    // Invalidate the hop in the T4 table and ask the destination again (route discovery).
    s.appr_sent = true;
    InvalidateHop(robot, target, false);
    SendHelpMsg(robot, s.help_dest, HelpMsg::kAsk, true, false, false, s.help_id);
  }
  if (d <= ctx_.cfg.app.rd_reach_m) {
    if (s.state == RobotHelpState::kGoToDestination) {
      SendHelpMsg(robot, s.help_dest, HelpMsg::kArrived, false, false, true, s.help_id);
      tasks_->Reinforce(robot, Task::kHelp, true);
      s.buffer[s.help_dest].help_id = -1;
      RobotEndHelp(robot);
      return;
    }
    InvalidateHop(robot, target, true);
    RobotFindNextHop(robot);
    if (s.state == RobotHelpState::kRequestNextHop || s.state == RobotHelpState::kIdle) return;
  } else {
    DriveTo(robot, target);
  }
  if (!ctx_.kernel.IsPending(s.control_timer)) {
    s.control_timer = ctx_.kernel.ScheduleIn(control_dt_, kEvRobotControl, robot);
  }
}

void HelpProtocol::RobotFail(int robot, bool notify_mote) {
  Robot& s = robot_at(robot);
  if (s.state == RobotHelpState::kIdle) return;
  if (notify_mote && s.assigned) {
    SendHelpMsg(robot, s.help_dest, HelpMsg::kGiveUp, false, false, false, s.help_id);
  }
  tasks_->Reinforce(robot, Task::kHelp, false);
  RobotEndHelp(robot);
}

void HelpProtocol::RobotEndHelp(int robot) {
  Robot& s = robot_at(robot);
  ctx_.kernel.Cancel(s.timer);
  ctx_.kernel.Cancel(s.trav_timer);
  ctx_.kernel.Cancel(s.control_timer);
  ctx_.kernel.Cancel(s.keepalive_timer);
  // Hops invalidated during the trip become usable again for later trips (choice).
  for (int16_t n : s.invalidated) {
    RouteTuple& r = net_->route(robot, Task::kHelp, s.help_dest, n);
    if (r.present) r.v = true;
  }
  s.invalidated.clear();
  s.state = RobotHelpState::kIdle;
  s.assigned = false;
  s.help_dest = -1;
  s.help_id = -1;
  world_->Park(robot - ctx_.motes);
  tasks_->EndTask(robot);
}

}  // namespace dolsim::sanet
