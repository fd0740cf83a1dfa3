// The calibration target: a chessboard given by its inner-corner counts and square size.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "stereodist/base/result.h"

namespace stereodist {

// A chessboard. Corners are ordered row-major as cv::findChessboardCorners gives them,
// `cols` per row; the board's own frame has X along a row, Y down the columns, Z = 0.
struct BoardSpec {
  int cols = 9;            // inner corners per row (the "9" of 9x6)
  int rows = 6;            // inner corners per column
  double square_mm = 0.0;  // side of one square; 0 = unknown (recording only)

  int CornerCount() const { return cols * rows; }
  cv::Size PatternSize() const { return {cols, rows}; }
  std::string Name() const;  // "9x6"

  // True if a 180 degree turn of the board maps it onto itself in colour as well as shape
  // (both counts even or both odd): then no detector can tell the first corner from the last,
  // and the two cameras of a pair may number the corners in opposite orders.
  bool IsAmbiguous() const { return cols % 2 == rows % 2; }

  // Counts in 3..64, not ambiguous, square_mm >= 0 (and > 0 if `need_square`).
  bool IsValid(std::string* error, bool need_square) const;
};

// Parses "COLSxROWS" ("9x6", "9X6"). The error names `flag`.
Result<BoardSpec> ParseBoardSize(const std::string& text, const std::string& flag = "--board");

// The board's corners in its own frame, in metres (square_mm / 1000 per square).
std::vector<cv::Point3f> BoardObjectPoints(const BoardSpec& board);

}  // namespace stereodist
