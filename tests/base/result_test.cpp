// MessageText: what an input says, quoted in an error message, keeps the message one line.
#include "stereodist/base/result.h"

#include <gtest/gtest.h>

#include <string>

namespace stereodist {
namespace {

TEST(MessageText, EscapesControlCharactersAndCutsLongText) {
  EXPECT_EQ(MessageText("detect.min_face_px"), "detect.min_face_px");
  EXPECT_EQ(MessageText("a\nb\tc\rd"), "a\\nb\\tc\\rd");
  EXPECT_EQ(MessageText(std::string("x\x01y\x7f", 4)), "x\\x01y\\x7f");
  EXPECT_EQ(MessageText(std::string(100, 'k'), 10), std::string(10, 'k') + "...");
  EXPECT_EQ(MessageText(std::string(10, 'k'), 10), std::string(10, 'k'));
  EXPECT_EQ(MessageText("caf\xc3\xa9"), "caf\xc3\xa9");  // UTF-8 is left as it is
  EXPECT_EQ(MessageText(""), "");
}

}  // namespace
}  // namespace stereodist
