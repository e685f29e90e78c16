#include "common/log.h"

#include <string>

#include "gtest/gtest.h"

namespace clpsweep {
namespace {

// Whatever a peer sends, a log line stays one line of bounded length.
TEST(LogTest, MessagesAreOneBoundedLine) {
  EXPECT_EQ(LogText("sweep 1 'fig4' accepted"), "sweep 1 'fig4' accepted");
  EXPECT_EQ(LogText("a\nI forged line\r\t\x01"), "a\\nI forged line\\r\\t\\x01");
  const std::string huge(10 << 20, 'n');
  const std::string cut = LogText("name '" + huge + "'");
  EXPECT_LE(cut.size(), kMaxLogMessageBytes + 64);
  EXPECT_NE(cut.find("10485767 bytes"), std::string::npos) << cut.substr(cut.size() - 80);
  // UTF-8 passes as it is, and is never cut inside a character.
  EXPECT_EQ(LogText("\xc3\xa9t\xc3\xa9"), "\xc3\xa9t\xc3\xa9");
  const std::string accents =
      LogText(std::string(kMaxLogMessageBytes - 1, 'a') + "\xc3\xa9\xc3\xa9");
  EXPECT_EQ(accents.substr(0, kMaxLogMessageBytes - 1), std::string(kMaxLogMessageBytes - 1, 'a'));
  EXPECT_EQ(accents[kMaxLogMessageBytes - 1], '.');
}

}  // namespace
}  // namespace clpsweep
