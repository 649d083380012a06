// The packet pool (ids, free list, live and peak counts) and the [node][task][destination] table.
#include <gtest/gtest.h>

#include <vector>

#include "sanet/packet.h"

namespace dolsim::sanet {
namespace {

TEST(PacketPoolTest, IdsAreReusedAndFreshPacketsAreDefault) {
  PacketPool pool;
  const PacketId a = pool.New();
  const PacketId b = pool.New();
  EXPECT_NE(a, b);
  pool[a].hops = 7;
  pool[a].task = Task::kVideo;
  pool.Free(a);
  EXPECT_EQ(pool.live(), 1);
  const PacketId c = pool.New();
  EXPECT_EQ(c, a);  // the free list first
  EXPECT_EQ(pool[c].hops, 0);
  EXPECT_EQ(pool[c].task, Task::kNone);
  EXPECT_EQ(pool[c].next, kNoPacket);
  EXPECT_EQ(pool.live(), 2);
  EXPECT_EQ(pool.peak(), 2);
}

TEST(PacketPoolTest, CloneCopiesAllButTheLinkAndSurvivesGrowth) {
  PacketPool pool;
  std::vector<PacketId> ids;
  const PacketId first = pool.New();
  pool[first].hops = 3;
  pool[first].origin = 11;
  pool[first].path[5] = 42;
  pool[first].next = 17;
  // Far past the initial capacity: the vector reallocates; ids stay valid.
  for (int i = 0; i < 20000; ++i) ids.push_back(pool.Clone(first));
  EXPECT_EQ(pool.live(), 20001);
  EXPECT_EQ(pool.peak(), 20001);
  for (PacketId id : {ids.front(), ids[4096], ids.back()}) {
    EXPECT_EQ(pool[id].hops, 3);
    EXPECT_EQ(pool[id].origin, 11);
    EXPECT_EQ(pool[id].path[5], 42);
    EXPECT_EQ(pool[id].next, kNoPacket);
  }
  for (PacketId id : ids) pool.Free(id);
  EXPECT_EQ(pool.live(), 1);
  EXPECT_EQ(pool.peak(), 20001);
}

TEST(NodeTaskDestTableTest, EveryEntryIsItsOwn) {
  NodeTaskDestTable<int> t;
  const int nodes = 5;
  t.Assign(nodes, -1);
  int k = 0;
  for (int n = 0; n < nodes; ++n) {
    for (Task task : kTasks) {
      for (int d = 0; d < nodes; ++d) t(n, task, d) = k++;
    }
  }
  k = 0;
  for (int n = 0; n < nodes; ++n) {
    for (Task task : kTasks) {
      for (int d = 0; d < nodes; ++d) EXPECT_EQ(t(n, task, d), k++);
    }
  }
}

TEST(TaskTest, NamesAndIndices) {
  for (int i = 0; i < kNumTasks; ++i) EXPECT_EQ(Index(TaskOf(i)), i);
  EXPECT_TRUE(IsDataTask(Task::kTemperature) && IsDataTask(Task::kSound) && IsDataTask(Task::kVideo));
  EXPECT_FALSE(IsDataTask(Task::kHelp) || IsDataTask(Task::kNone));
  EXPECT_EQ(DataType(Task::kSound), PacketType::kSound);
  EXPECT_EQ(DataType(Task::kHelp), PacketType::kHelpRequest);
}

}  // namespace
}  // namespace dolsim::sanet
