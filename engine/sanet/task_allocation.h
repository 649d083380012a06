// Task allocation (thesis Sec. 6.3, 6.5): each agent keeps a tau per task, selects a task by
// Eq. 6.1 every task period once it knows the base's address, reinforces by Eqs. 6.2 / 6.3, and
// runs the data tasks T1-T3 (one temperature packet, or a sound / video stream in chunks). T4 is
// handed to help_protocol.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "sanet/sanet_context.h"

namespace dolsim::sanet {

class AntHocNet;
class HelpProtocol;

class TaskAllocation {
 public:
  explicit TaskAllocation(SanetContext& ctx) : ctx_(ctx) {}
  void Init(AntHocNet* net, HelpProtocol* help);

  std::array<double, kNumTasks> TaskProbabilities(int agent) const;  // Eq. 6.1
  void Reinforce(int agent, Task task, bool success);                 // Eqs. 6.2 / 6.3
  void OnBaseLearned(int agent);
  void StartTask(int agent, Task task);  // scripting: now, ignoring Eq. 6.1
  void EndTask(int agent);
  // RouteFailure or ERROR about a data packet: Eq. 6.3 once per task instance; a stream stops.
  void OnTaskFailure(int agent, Task task, uint32_t instance);
  // One data packet of `task` from `from` to `to` (tests).
  void SendProbe(int from, int to, Task task, int bytes);

  // Events.
  void OnSelectTask(int agent);
  void OnStreamChunk(int agent);

  bool knows_base(int agent) const { return agents_[agent].base_known; }
  double tau(int agent, Task task) const { return agents_[agent].tau[Index(task)]; }
  Task current_task(int agent) const { return agents_[agent].task; }

 private:
  struct Agent {
    std::array<double, kNumTasks> tau{};
    bool base_known = false;
    Task task = Task::kNone;  // current task
    uint32_t instance = 0;
    std::array<uint32_t, 8> failed_ring{};  // task instances already reinforced as failed
    int failed_pos = 0;
    EventHandle task_timer;
    // Streams (T2, T3).
    int chunks_left = 0;
    bool chunk_first = false;
    EventHandle chunk_timer;
  };
  void BeginTask(int agent, Task task);

  SanetContext& ctx_;
  AntHocNet* net_ = nullptr;
  HelpProtocol* help_ = nullptr;
  std::vector<Agent> agents_;
};

}  // namespace dolsim::sanet
