// The discrete-event kernel: (time, priority, insertion) order, ties, O(log n) cancel, handles.
#include "sanet/event_kernel.h"

#include <gtest/gtest.h>

#include <vector>

#include "dolsim/core/random.h"

namespace dolsim::sanet {
namespace {

TEST(EventKernelTest, FiresInTimeOrder) {
  EventKernel k;
  const SimTime times[] = {50, 10, 40, 20, 30};
  for (int i = 0; i < 5; ++i) k.ScheduleAt(times[i], 0, i);
  FiredEvent ev;
  std::vector<SimTime> got;
  while (k.PopNext(kNever, &ev)) {
    got.push_back(ev.time);
    EXPECT_EQ(k.now(), ev.time);
  }
  EXPECT_EQ(got, (std::vector<SimTime>{10, 20, 30, 40, 50}));
}

TEST(EventKernelTest, TiesBreakByPriorityThenInsertion) {
  EventKernel k;
  k.ScheduleAt(100, 0, 0, 0, 5);
  k.ScheduleAt(100, 0, 1, 0, 0);
  k.ScheduleAt(100, 0, 2, 0, 0);
  k.ScheduleAt(100, 0, 3, 0, -3);
  k.ScheduleAt(100, 0, 4, 0, 0);
  FiredEvent ev;
  std::vector<int> order;
  while (k.PopNext(kNever, &ev)) order.push_back(ev.node);
  EXPECT_EQ(order, (std::vector<int>{3, 1, 2, 4, 0}));
}

TEST(EventKernelTest, CancelRemovesOnlyThatEvent) {
  EventKernel k;
  std::vector<EventHandle> h;
  for (int i = 0; i < 10; ++i) h.push_back(k.ScheduleAt(10 * (i + 1), 0, i));
  EXPECT_TRUE(k.Cancel(h[3]));
  EXPECT_FALSE(h[3].valid());
  EXPECT_TRUE(k.Cancel(h[0]));
  EXPECT_TRUE(k.Cancel(h[9]));
  EXPECT_EQ(k.pending(), 7u);
  FiredEvent ev;
  std::vector<int> order;
  while (k.PopNext(kNever, &ev)) order.push_back(ev.node);
  EXPECT_EQ(order, (std::vector<int>{1, 2, 4, 5, 6, 7, 8}));
}

TEST(EventKernelTest, StaleHandleIsHarmlessAfterSlotReuse) {
  EventKernel k;
  EventHandle a = k.ScheduleAt(5, 0, 1);
  const EventHandle a_copy = a;
  FiredEvent ev;
  ASSERT_TRUE(k.PopNext(kNever, &ev));
  EventHandle b = k.ScheduleAt(7, 0, 2);  // reuses a's slot
  EXPECT_EQ(b.slot, a_copy.slot);
  EXPECT_FALSE(k.IsPending(a_copy));
  EventHandle stale = a_copy;
  EXPECT_FALSE(k.Cancel(stale));
  EXPECT_TRUE(k.IsPending(b));
  ASSERT_TRUE(k.PopNext(kNever, &ev));
  EXPECT_EQ(ev.node, 2);
}

TEST(EventKernelTest, PopNextStopsAtHorizon) {
  EventKernel k;
  k.ScheduleAt(100, 0, 1);
  FiredEvent ev;
  EXPECT_FALSE(k.PopNext(99, &ev));
  EXPECT_TRUE(k.PopNext(100, &ev));
}

// Random schedules and cancels against a sorted reference.
TEST(EventKernelTest, RandomScheduleCancelMatchesReference) {
  EventKernel k;
  Rng rng(7);
  struct Ref {
    SimTime t;
    int prio;
    uint64_t seq;
    int id;
    EventHandle h;
    bool live;
  };
  std::vector<Ref> refs;
  uint64_t seq = 0;
  for (int i = 0; i < 5000; ++i) {
    const SimTime t = static_cast<SimTime>(rng.Next() % 1000);
    const int prio = static_cast<int>(rng.Next() % 3) - 1;
    refs.push_back({t, prio, seq++, i, k.ScheduleAt(t, 0, i, 0, static_cast<int8_t>(prio)), true});
    if (rng.Uniform() < 0.3) {
      Ref& r = refs[rng.Next() % refs.size()];
      EXPECT_EQ(k.Cancel(r.h), r.live);
      r.live = false;
    }
  }
  std::vector<Ref> live;
  for (const Ref& r : refs) {
    if (r.live) live.push_back(r);
  }
  std::sort(live.begin(), live.end(), [](const Ref& a, const Ref& b) {
    if (a.t != b.t) return a.t < b.t;
    if (a.prio != b.prio) return a.prio < b.prio;
    return a.seq < b.seq;
  });
  FiredEvent ev;
  size_t i = 0;
  while (k.PopNext(kNever, &ev)) {
    ASSERT_LT(i, live.size());
    EXPECT_EQ(ev.node, live[i].id);
    ++i;
  }
  EXPECT_EQ(i, live.size());
}

}  // namespace
}  // namespace dolsim::sanet
