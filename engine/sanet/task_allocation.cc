#include "sanet/task_allocation.h"

#include <algorithm>
#include <cmath>

#include "sanet/anthocnet.h"
#include "sanet/help_protocol.h"

namespace dolsim::sanet {

void TaskAllocation::Init(AntHocNet* net, HelpProtocol* help) {
  net_ = net;
  help_ = help;
  agents_.resize(static_cast<size_t>(ctx_.agents));
  for (Agent& a : agents_) a.tau.fill(ctx_.cfg.app.tau_init);
}

std::array<double, kNumTasks> TaskAllocation::TaskProbabilities(int agent) const {
  std::array<double, kNumTasks> p{};
  double total = 0;
  for (int i = 0; i < kNumTasks; ++i) {
    p[i] = std::pow(agents_[agent].tau[i], ctx_.cfg.app.beta_task);  // Eq. 6.1
    total += p[i];
  }
  for (double& v : p) v /= total;
  return p;
}

void TaskAllocation::Reinforce(int agent, Task task, bool success) {
  const AppConfig& app = ctx_.cfg.app;
  double& t = agents_[agent].tau[Index(task)];
  t = success ? std::min(app.tau_max, t + app.delta_tau)    // Eq. 6.2
              : std::max(app.tau_min, t - app.delta_tau);   // Eq. 6.3
}

void TaskAllocation::OnBaseLearned(int agent) {
  Agent& s = agents_[agent];
  if (s.base_known) return;
  s.base_known = true;
  // The address travels on in this node's HelloMessage: send one now (choice, docs/sanet.md).
  if (ctx_.scenario.hellos && ctx_.cfg.network.hello_on_base_learned) net_->SendHello(agent);
  if (ctx_.scenario.autonomous_tasks && s.task == Task::kNone && !ctx_.kernel.IsPending(s.task_timer)) {
    s.task_timer = ctx_.kernel.ScheduleIn(
        FromSeconds(ctx_.cfg.app.task_period_s * ctx_.rng_task[agent].Uniform()), kEvTaskSelect,
        agent);
  }
}

void TaskAllocation::OnSelectTask(int agent) {
  Agent& s = agents_[agent];
  s.task_timer = EventHandle{};
  if (s.task != Task::kNone) return;
  const std::array<double, kNumTasks> p = TaskProbabilities(agent);
  double u = ctx_.rng_task[agent].Uniform();
  Task task = Task::kHelp;  // the last one
  for (int i = 0; i < kNumTasks; ++i) {
    if (u < p[i]) {
      task = TaskOf(i);
      break;
    }
    u -= p[i];
  }
  BeginTask(agent, task);
}

void TaskAllocation::StartTask(int agent, Task task) {
  Agent& s = agents_[agent];
  ctx_.kernel.Cancel(s.task_timer);
  if (s.task != Task::kNone) return;
  BeginTask(agent, task);
}

void TaskAllocation::BeginTask(int agent, Task task) {
  Agent& s = agents_[agent];
  s.task = task;
  ++s.instance;
  if (IsDataTask(task)) {
    const AppConfig& app = ctx_.cfg.app;
    Reinforce(agent, task, true);  // success by default, right after the selection (Sec. 6.5)
    if (task == Task::kTemperature) {
      s.chunks_left = 1;
    } else {
      const int bytes = task == Task::kSound ? app.sound_stream_bytes : app.video_stream_bytes;
      s.chunks_left = std::max(1, (bytes + app.stream_chunk_bytes - 1) / app.stream_chunk_bytes);
    }
    s.chunk_first = true;
    OnStreamChunk(agent);
    return;
  }
  if (ctx_.is_robot(agent)) {
    help_->BeginRobotHelp(agent);  // Fig. 6.2 "start"
  } else {
    help_->BeginMoteHelp(agent);  // Fig. 6.1 "start"
  }
}

void TaskAllocation::EndTask(int agent) {
  Agent& s = agents_[agent];
  s.task = Task::kNone;
  ctx_.kernel.Cancel(s.chunk_timer);
  if (ctx_.scenario.autonomous_tasks && s.base_known) {
    ctx_.kernel.Cancel(s.task_timer);
    s.task_timer = ctx_.kernel.ScheduleIn(FromSeconds(ctx_.cfg.app.task_period_s), kEvTaskSelect,
                                          agent);
  }
}

void TaskAllocation::OnStreamChunk(int agent) {
  Agent& s = agents_[agent];
  s.chunk_timer = EventHandle{};
  if (!IsDataTask(s.task)) return;
  const Task task = s.task;
  const AppConfig& app = ctx_.cfg.app;
  if (!s.chunk_first && net_->DiscoveryPending(agent, task, ctx_.base())) {
    // The stream waits while its route is being discovered.
    s.chunk_timer = ctx_.kernel.ScheduleIn(FromSeconds(app.stream_chunk_interval_s),
                                           kEvStreamChunk, agent);
    return;
  }
  const PacketId id = ctx_.pool.New();
  Packet& p = ctx_.P(id);
  p.type = DataType(task);
  p.task = task;
  p.dest = static_cast<int16_t>(ctx_.base());
  p.first_of_stream = s.chunk_first;
  p.instance = s.instance;
  const int payload = task == Task::kTemperature ? app.temperature_packet_bytes : app.stream_chunk_bytes;
  p.bytes = payload + ctx_.cfg.network.route_info_bytes;
  ++ctx_.counter(p.type).originated;
  s.chunk_first = false;
  --s.chunks_left;
  net_->SendFromOrigin(agent, id);
  if (s.task != task) return;  // the send failed synchronously and ended the task
  if (s.chunks_left > 0) {
    s.chunk_timer = ctx_.kernel.ScheduleIn(FromSeconds(app.stream_chunk_interval_s),
                                           kEvStreamChunk, agent);
  } else {
    EndTask(agent);
  }
}

void TaskAllocation::SendProbe(int from, int to, Task task, int bytes) {
  const PacketId id = ctx_.pool.New();
  Packet& p = ctx_.P(id);
  p.type = DataType(task);
  p.task = task;
  p.dest = static_cast<int16_t>(to);
  p.first_of_stream = true;
  p.bytes = bytes;
  ++ctx_.counter(p.type).originated;
  net_->SendFromOrigin(from, id);
}

void TaskAllocation::OnTaskFailure(int agent, Task task, uint32_t instance) {
  if (!IsDataTask(task)) return;
  Agent& s = agents_[agent];
  const uint32_t key = instance * kNumTasks + static_cast<uint32_t>(Index(task)) + 1;
  for (uint32_t k : s.failed_ring) {
    if (k == key) return;
  }
  s.failed_ring[s.failed_pos] = key;
  s.failed_pos = (s.failed_pos + 1) % static_cast<int>(s.failed_ring.size());
  Reinforce(agent, task, false);
  if (s.task == task && s.instance == instance) EndTask(agent);
}

}  // namespace dolsim::sanet
