#include "stereodist/calib/board.h"

#include <charconv>

namespace stereodist {

std::string BoardSpec::Name() const { return std::to_string(cols) + "x" + std::to_string(rows); }

bool BoardSpec::IsValid(std::string* error, bool need_square) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (cols < 3 || rows < 3 || cols > 64 || rows > 64) {
    return fail("board " + Name() + ": inner-corner counts must be 3..64");
  }
  if (IsAmbiguous()) {
    return fail("board " + Name() +
                ": one inner-corner count must be even and the other odd (with both " +
                (cols % 2 == 0 ? "even" : "odd") +
                " the board looks the same turned by 180 degrees, so the corner order is "
                "ambiguous); use e.g. 9x6");
  }
  if (!(square_mm >= 0.0) || (need_square && !(square_mm > 0.0))) {
    return fail("--square-mm must be a positive length in millimetres, got " +
                std::to_string(square_mm));
  }
  return true;
}

Result<BoardSpec> ParseBoardSize(const std::string& text, const std::string& flag) {
  auto bad = [&] {
    return MakeError(ErrorCode::kInvalidArgument,
                     flag + " '" + text + "': expected COLSxROWS inner corners, e.g. 9x6");
  };
  size_t x = text.find_first_of("xX");
  if (x == std::string::npos || x == 0 || x + 1 >= text.size()) return bad();
  BoardSpec b;
  const char* s = text.data();
  auto r1 = std::from_chars(s, s + x, b.cols);
  auto r2 = std::from_chars(s + x + 1, s + text.size(), b.rows);
  if (r1.ec != std::errc() || r1.ptr != s + x || r2.ec != std::errc() ||
      r2.ptr != s + text.size()) {
    return bad();
  }
  std::string err;
  if (!b.IsValid(&err, false)) return MakeError(ErrorCode::kInvalidArgument, flag + ": " + err);
  return b;
}

std::vector<cv::Point3f> BoardObjectPoints(const BoardSpec& board) {
  std::vector<cv::Point3f> pts;
  pts.reserve(board.CornerCount());
  const float s = static_cast<float>(board.square_mm * 1e-3);
  for (int r = 0; r < board.rows; ++r) {
    for (int c = 0; c < board.cols; ++c) pts.emplace_back(c * s, r * s, 0.0f);
  }
  return pts;
}

}  // namespace stereodist
