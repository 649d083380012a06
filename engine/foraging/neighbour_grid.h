// A uniform grid of robot positions for neighbour queries over a square around the arena's
// centre (issue 14, large groups): built in O(G + cells), each query visits the 3 x 3 cells around
// a robot. Candidates come out in increasing robot index, so that a loop over them visits the
// same robots in the same order as a plain loop over all robots that skips the far ones.
// No allocation after the first Build.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

namespace dolsim::foraging {

class NeighbourGrid {
 public:
  // Cells of at least `reach` (every pair closer than reach centre to centre is in adjacent
  // cells) over [-half, half]^2, at most kMaxCells a side; positions outside go to the border
  // cells.
  void Init(double half, double reach, int robots) {
    cell_ = std::max(1.01 * reach, 2 * half / kMaxCells);  // 1 % against rounding at borders
    n_ = std::max(1, std::min(kMaxCells, static_cast<int>(std::ceil(2 * half / cell_))));
    origin_ = -half;
    start_.assign(static_cast<size_t>(n_) * n_ + 1, 0);
    cursor_.assign(static_cast<size_t>(n_) * n_, 0);
    items_.assign(static_cast<size_t>(robots), 0);
    cell_of_.assign(static_cast<size_t>(robots), 0);
  }
  bool initialised() const { return n_ > 0; }

  // position(j, &x, &y) for j in [0, robots).
  template <typename Position>
  void Build(Position&& position) {
    std::fill(start_.begin(), start_.end(), 0);
    const int robots = static_cast<int>(cell_of_.size());
    for (int j = 0; j < robots; ++j) {
      double x, y;
      position(j, &x, &y);
      const int c = Index(y) * n_ + Index(x);
      cell_of_[static_cast<size_t>(j)] = c;
      ++start_[static_cast<size_t>(c) + 1];
    }
    for (size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
    std::copy(start_.begin(), start_.end() - 1, cursor_.begin());
    for (int j = 0; j < robots; ++j) {  // counting sort, stable: ascending index in a cell
      int& at = cursor_[static_cast<size_t>(cell_of_[static_cast<size_t>(j)])];
      items_[static_cast<size_t>(at++)] = j;
    }
  }

  // The robots in the 3 x 3 cells around `robot`'s, but itself; with above_only, only those of
  // a higher index (each pair once). Ascending.
  void Candidates(int robot, std::vector<int>& out, bool above_only = false) const {
    out.clear();
    const int c = cell_of_[static_cast<size_t>(robot)];
    const int cx = c % n_, cy = c / n_;
    for (int y = std::max(0, cy - 1); y <= std::min(n_ - 1, cy + 1); ++y) {
      for (int x = std::max(0, cx - 1); x <= std::min(n_ - 1, cx + 1); ++x) {
        const size_t k = static_cast<size_t>(y) * n_ + x;
        for (int at = start_[k]; at < start_[k + 1]; ++at) {
          const int j = items_[static_cast<size_t>(at)];
          if (above_only ? j > robot : j != robot) out.push_back(j);
        }
      }
    }
    std::sort(out.begin(), out.end());
  }

 private:
  static constexpr int kMaxCells = 256;
  int Index(double v) const {
    const double k = std::floor((v - origin_) / cell_);
    if (!(k >= 0)) return 0;  // also NaN
    return k >= n_ ? n_ - 1 : static_cast<int>(k);
  }

  double origin_ = 0, cell_ = 1;
  int n_ = 0;
  std::vector<int> start_, cursor_, items_, cell_of_;
};

}  // namespace dolsim::foraging
