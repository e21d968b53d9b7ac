#pragma once
/// @file Uniform discretisation of continuous ranges into levels (the paper's Fig. 3).

#include <array>
#include <cassert>
#include <span>

namespace qbeam {

/// [lo, hi] cut into `levels` equal intervals. Values outside the range clamp to the end levels.
/// @note All methods are real-time safe.
class Grid1D {
 public:
  Grid1D() = default;
  Grid1D(double lo, double hi, int levels);

  [[nodiscard]] int levels() const { return levels_; }
  [[nodiscard]] double lo() const { return lo_; }
  [[nodiscard]] double hi() const { return hi_; }
  [[nodiscard]] double width() const { return (hi_ - lo_) / levels_; }
  /// The level holding `value`; the upper edge belongs to the last level.
  [[nodiscard]] int index(double value) const;
  /// Centre of level i.
  [[nodiscard]] double centre(int i) const { return lo_ + (i + 0.5) * width(); }
  /// Edge i for i in [0, levels]: edge(0) = lo, edge(levels) = hi.
  [[nodiscard]] double edge(int i) const { return lo_ + i * width(); }

 private:
  double lo_ = 0.0;
  double hi_ = 1.0;
  int levels_ = 1;
};

/// The product of up to kMaxDims 1-D grids, flattened row-major (first dimension slowest).
class StateGrid {
 public:
  static constexpr int kMaxDims = 3;

  StateGrid() = default;
  explicit StateGrid(std::span<const Grid1D> dims);

  [[nodiscard]] int dims() const { return dims_count_; }
  [[nodiscard]] const Grid1D& dim(int d) const { return dims_[static_cast<std::size_t>(d)]; }
  [[nodiscard]] int size() const;
  /// Flat index of a point with dims() coordinates.
  [[nodiscard]] int index(std::span<const double> point) const;
  /// Per-dimension level of a flat index.
  [[nodiscard]] int level(int flat, int d) const;
  /// Centre coordinate of a flat index along dimension d.
  [[nodiscard]] double centre(int flat, int d) const { return dim(d).centre(level(flat, d)); }

 private:
  std::array<Grid1D, kMaxDims> dims_{};
  int dims_count_ = 0;
};

/// `count` evenly spaced values from lo to hi inclusive (the paper's action set: 10 angles over
/// ±20°, so the smallest are ±2.22° and there is no 0° action).
void linspace(double lo, double hi, std::span<double> out);

}  // namespace qbeam
