#include "qbeam/core/grid.hpp"

#include <cmath>
#include <stdexcept>

namespace qbeam {

Grid1D::Grid1D(double lo, double hi, int levels) : lo_(lo), hi_(hi), levels_(levels) {
  if (!(hi > lo) || levels < 1) {
    throw std::invalid_argument("Grid1D needs hi > lo and at least one level");
  }
}

int Grid1D::index(double value) const {
  const double scaled = std::floor((value - lo_) / width());
  if (!(scaled >= 0.0)) {  // also catches NaN
    return 0;
  }
  if (scaled >= levels_) {
    return levels_ - 1;
  }
  return static_cast<int>(scaled);
}

StateGrid::StateGrid(std::span<const Grid1D> dims) {
  if (dims.empty() || dims.size() > kMaxDims) {
    throw std::invalid_argument("StateGrid takes 1 to 3 dimensions");
  }
  for (std::size_t d = 0; d < dims.size(); ++d) {
    dims_[d] = dims[d];
  }
  dims_count_ = static_cast<int>(dims.size());
}

int StateGrid::size() const {
  int n = 1;
  for (int d = 0; d < dims_count_; ++d) {
    n *= dim(d).levels();
  }
  return n;
}

int StateGrid::index(std::span<const double> point) const {
  assert(static_cast<int>(point.size()) >= dims_count_);
  int flat = 0;
  for (int d = 0; d < dims_count_; ++d) {
    flat = flat * dim(d).levels() + dim(d).index(point[static_cast<std::size_t>(d)]);
  }
  return flat;
}

int StateGrid::level(int flat, int d) const {
  for (int k = dims_count_ - 1; k > d; --k) {
    flat /= dim(k).levels();
  }
  return flat % dim(d).levels();
}

void linspace(double lo, double hi, std::span<double> out) {
  const std::size_t n = out.size();
  for (std::size_t i = 0; i < n; ++i) {
    out[i] = n == 1 ? 0.5 * (lo + hi)
                    : lo + (hi - lo) * static_cast<double>(i) / static_cast<double>(n - 1);
  }
}

}  // namespace qbeam
