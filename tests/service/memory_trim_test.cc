// dolsimd's trimmer (server/dolsimd/memory_trim.h): it trims when the heap's free bytes grew by
// kMinFreedBytes since the last trim, and follows reuse down.
#include "server/dolsimd/memory_trim.h"

#include <gtest/gtest.h>


namespace dolsim::dolsimd {
namespace {

TEST(MemoryTrimTest, TrimsWhenAMebibyteMoreIsFreeThanAtTheLastTrim) {
  size_t at_last = 0;
  EXPECT_TRUE(ShouldTrim(kMinFreedBytes, &at_last)) << "the first look after start-up";
  at_last = 5 * kMinFreedBytes;  // after that trim
  EXPECT_FALSE(ShouldTrim(5 * kMinFreedBytes, &at_last)) << "nothing freed since";
  EXPECT_FALSE(ShouldTrim(5 * kMinFreedBytes + kMinFreedBytes / 2, &at_last));
  EXPECT_TRUE(ShouldTrim(6 * kMinFreedBytes, &at_last)) << "a burst ended";
  // Free memory reused (fewer free bytes): the level follows it down, so that freeing 1 MiB
  // again counts from there.
  EXPECT_FALSE(ShouldTrim(2 * kMinFreedBytes, &at_last));
  EXPECT_EQ(at_last, 2 * kMinFreedBytes);
  EXPECT_TRUE(ShouldTrim(3 * kMinFreedBytes, &at_last));
}


}  // namespace
}  // namespace dolsim::dolsimd
