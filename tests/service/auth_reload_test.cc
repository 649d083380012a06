// The failure limit and the token-file reload of server/service/auth.cc (issue 10, item 4
// leftovers). Service level, over gRPC and REST, with SIGHUP: tests/e2e/auth_test.cc.
#include <gtest/gtest.h>

#include <chrono>
#include <set>
#include <string>
#include <thread>

#include "dolsim/auth/tokens.h"
#include "dolsim/service/auth.h"
#include "tests/common/temp_files.h"

namespace dolsim::service {
namespace {

using Clock = AuthFailureLimiter::Clock;
using std::chrono::milliseconds;

TEST(AuthFailureLimiterTest, BurstThenOneTryPerRefillAndOnlyForThatPeer) {
  AuthFailureLimiter limiter({/*burst=*/3, /*per_second=*/2});
  const Clock::time_point t0 = Clock::now();
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(limiter.RetryAfter("peer:10.0.0.1", t0), 0) << i;
    limiter.Failed("peer:10.0.0.1", t0);
  }
  // Out of budget: refused for 1 / per_second, and only this address.
  EXPECT_DOUBLE_EQ(limiter.RetryAfter("peer:10.0.0.1", t0), 0.5);
  EXPECT_EQ(limiter.RetryAfter("peer:10.0.0.2", t0), 0);
  EXPECT_GT(limiter.RetryAfter("peer:10.0.0.1", t0 + milliseconds(400)), 0);
  // One try regained after 0.5 s; failing it empties the budget again.
  EXPECT_EQ(limiter.RetryAfter("peer:10.0.0.1", t0 + milliseconds(500)), 0);
  limiter.Failed("peer:10.0.0.1", t0 + milliseconds(500));
  EXPECT_DOUBLE_EQ(limiter.RetryAfter("peer:10.0.0.1", t0 + milliseconds(500)), 0.5);
  // Never longer than 1 / per_second after the last failure, however many came before.
  for (int i = 0; i < 1000; ++i) limiter.Failed("peer:10.0.0.3", t0);
  EXPECT_DOUBLE_EQ(limiter.RetryAfter("peer:10.0.0.3", t0), 0.5);
  EXPECT_EQ(limiter.RetryAfter("peer:10.0.0.3", t0 + milliseconds(500)), 0);
  // The full burst is back after burst / per_second.
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(limiter.RetryAfter("peer:10.0.0.3", t0 + milliseconds(2000)), 0);
    limiter.Failed("peer:10.0.0.3", t0 + milliseconds(2000));
  }
  EXPECT_GT(limiter.RetryAfter("peer:10.0.0.3", t0 + milliseconds(2000)), 0);
}

TEST(AuthFailureLimiterTest, BurstZeroIsNoLimitAndTheTableIsBounded) {
  AuthFailureLimiter off({/*burst=*/0, /*per_second=*/1});
  const Clock::time_point t0 = Clock::now();
  for (int i = 0; i < 100; ++i) off.Failed("peer:a", t0);
  EXPECT_EQ(off.RetryAfter("peer:a", t0), 0);
  EXPECT_EQ(off.tracked(), 0u);

  // Many addresses (an IPv6 spray): the table stays at its ceiling; buckets that refilled are
  // dropped to make room.
  AuthFailureLimiter limiter({/*burst=*/2, /*per_second=*/1});
  for (size_t i = 0; i < AuthFailureLimiter::kMaxTracked + 100; ++i) {
    limiter.Failed("peer:" + std::to_string(i), t0);
  }
  EXPECT_EQ(limiter.tracked(), AuthFailureLimiter::kMaxTracked);
  limiter.Failed("peer:late", t0 + std::chrono::seconds(10));  // everyone else has refilled
  EXPECT_EQ(limiter.tracked(), 1u);
}

std::string Line(const std::string& token, const std::string& principal, const char* role) {
  return auth::HashToken(token) + " " + principal + " " + role + "\n";
}

TEST(AuthenticatorReloadTest, ReloadSwapsTheTableAndABadFileKeepsTheOld) {
  test_files::TempDir dir;
  const std::string path = dir.File("tokens");
  test_files::WriteFile(path, Line("alice-token-0123456789", "alice", "submitter"));
  absl::StatusOr<std::unique_ptr<Authenticator>> a = Authenticator::FromFile(path, {});
  ASSERT_TRUE(a.ok()) << a.status();
  const uint64_t g0 = (*a)->generation();

  test_files::WriteFile(path, "not a token line\n");
  const absl::Status bad = (*a)->Reload();
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument) << bad;
  EXPECT_EQ((*a)->generation(), g0) << "a bad file changes nothing";

  test_files::WriteFile(path, Line("bob-token-0123456789abc", "bob", "reader"));
  ASSERT_TRUE((*a)->Reload().ok());
  EXPECT_EQ((*a)->generation(), g0 + 1);
}

TEST(AuthenticatorReloadTest, AChangedFileIsReadWithoutASignal) {
  test_files::TempDir dir;
  const std::string path = dir.File("tokens");
  test_files::WriteFile(path, Line("alice-token-0123456789", "alice", "submitter"));
  absl::StatusOr<std::unique_ptr<Authenticator>> a = Authenticator::FromFile(path, {});
  ASSERT_TRUE(a.ok()) << a.status();
  const uint64_t g0 = (*a)->generation();
  // Unchanged: nothing is read again, however often it is asked.
  std::this_thread::sleep_for(Authenticator::kReloadCheckInterval + milliseconds(100));
  EXPECT_EQ((*a)->generation(), g0);
  test_files::WriteFile(path, Line("alice-token-0123456789", "alice", "submitter") +
                                  Line("bob-token-0123456789abc", "bob", "reader"));
  // Seen at the first look after the check interval.
  const Clock::time_point until = Clock::now() + std::chrono::seconds(5);
  while ((*a)->generation() == g0 && Clock::now() < until) {
    std::this_thread::sleep_for(milliseconds(50));
  }
  EXPECT_EQ((*a)->generation(), g0 + 1);
}

TEST(AuthenticatorReloadTest, OpenModeAndTablesWithoutFileDoNothing) {
  Authenticator open;
  EXPECT_FALSE(open.enabled());
  EXPECT_TRUE(open.Reload().ok());
  EXPECT_EQ(open.generation(), 0u);
  absl::StatusOr<auth::TokenTable> t =
      auth::TokenTable::Parse(Line("alice-token-0123456789", "alice", "admin"), "t");
  ASSERT_TRUE(t.ok());
  Authenticator fixed(*std::move(t));
  EXPECT_TRUE(fixed.enabled());
  EXPECT_TRUE(fixed.Reload().ok());
  EXPECT_EQ(fixed.generation(), 0u);
}

// Generated tokens never start with '-' (a web-safe base64 draw does 1 time in 64, and the CLI then
// read it as an option: AuthHashTokenTest's --generate step failed that way once under ctest),
// have 43 characters and do not repeat. 2 000 draws meet about 31 leading '-' before the redraw.
TEST(GenerateTokenTest, NeverLooksLikeAnOption) {
  std::set<std::string> seen;
  for (int i = 0; i < 2000; ++i) {
    const absl::StatusOr<std::string> t = auth::GenerateToken();
    ASSERT_TRUE(t.ok()) << t.status();
    ASSERT_EQ(t->size(), 43u) << *t;
    ASSERT_NE(t->front(), '-') << *t;
    seen.insert(*t);
  }
  EXPECT_EQ(seen.size(), 2000u);
}

}  // namespace
}  // namespace dolsim::service
