#include "common/status_macros.h"

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gtest/gtest.h"

namespace clpsweep {
namespace {

absl::Status Check(int v, int* calls) {
  ++*calls;
  if (v < 0) return absl::InvalidArgumentError("negative");
  return absl::OkStatus();
}

absl::Status Twice(int v, int* calls, bool* reached_end) {
  CLPSWEEP_RETURN_IF_ERROR(Check(v, calls));
  CLPSWEEP_RETURN_IF_ERROR(Check(v, calls));
  *reached_end = true;
  return absl::OkStatus();
}

TEST(StatusMacrosTest, ReturnIfErrorReturnsTheFirstErrorAndEvaluatesOnce) {
  int calls = 0;
  bool reached_end = false;
  EXPECT_TRUE(Twice(1, &calls, &reached_end).ok());
  EXPECT_EQ(calls, 2);
  EXPECT_TRUE(reached_end);

  calls = 0;
  reached_end = false;
  const absl::Status s = Twice(-1, &calls, &reached_end);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "negative");
  EXPECT_EQ(calls, 1);
  EXPECT_FALSE(reached_end);
}

absl::StatusOr<std::unique_ptr<std::string>> Make(bool ok, int* calls) {
  ++*calls;
  if (!ok) return absl::NotFoundError("none");
  return std::make_unique<std::string>("made");
}

// A move-only value, declared and assigned, twice in one function (the
// temporaries must not collide).
absl::StatusOr<std::string> Join(bool first, bool second, int* calls) {
  CLPSWEEP_ASSIGN_OR_RETURN(std::unique_ptr<std::string> a, Make(first, calls));
  std::unique_ptr<std::string> b;
  CLPSWEEP_ASSIGN_OR_RETURN(b, Make(second, calls));
  return *a + "+" + *b;
}

TEST(StatusMacrosTest, AssignOrReturnMovesTheValueOrReturnsTheStatus) {
  int calls = 0;
  absl::StatusOr<std::string> both = Join(true, true, &calls);
  ASSERT_TRUE(both.ok());
  EXPECT_EQ(*both, "made+made");
  EXPECT_EQ(calls, 2);

  calls = 0;
  absl::StatusOr<std::string> second = Join(true, false, &calls);
  EXPECT_EQ(second.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(calls, 2);

  calls = 0;
  EXPECT_EQ(Join(false, true, &calls).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(calls, 1);
}

}  // namespace
}  // namespace clpsweep
