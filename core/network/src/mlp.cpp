#include "qbeam/core/mlp.hpp"

#include <cmath>
#include <stdexcept>

namespace qbeam {
namespace {

/// tanh through one exp: 1 − 2/(e^{2z} + 1). Exact at the saturated ends (e^{2z} overflows to
/// inf or underflows to 0) and within a few 1e-16 of std::tanh in between, at about half its cost.
inline double fast_tanh(double z) { return 1.0 - 2.0 / (std::exp(2.0 * z) + 1.0); }

}  // namespace

Mlp::Mlp(int inputs, int hidden)
    : w1_(Eigen::MatrixXd::Zero(hidden, inputs)),
      b1_(Eigen::VectorXd::Zero(hidden)),
      w2_(Eigen::VectorXd::Zero(hidden)),
      input_offset_(Eigen::VectorXd::Zero(inputs)),
      input_scale_(Eigen::VectorXd::Ones(inputs)) {
  if (inputs < 1 || hidden < 1) {
    throw std::invalid_argument("Mlp needs at least one input and one hidden unit");
  }
}

void Mlp::set_input_range(int i, double lo, double hi) {
  if (!(hi > lo)) {
    throw std::invalid_argument("input range needs hi > lo");
  }
  input_offset_(i) = 0.5 * (lo + hi);
  input_scale_(i) = 2.0 / (hi - lo);
}

void Mlp::set_output_range(double lo, double hi) {
  if (!(hi > lo)) {
    throw std::invalid_argument("output range needs hi > lo");
  }
  output_offset_ = 0.5 * (lo + hi);
  output_scale_ = 0.5 * (hi - lo);
}

double Mlp::input_lo(int i) const { return input_offset_(i) - 1.0 / input_scale_(i); }
double Mlp::input_hi(int i) const { return input_offset_(i) + 1.0 / input_scale_(i); }

void Mlp::normalise(std::span<const double> x, std::span<double> x_hat) const {
  for (int i = 0; i < inputs(); ++i) {
    const auto k = static_cast<std::size_t>(i);
    x_hat[k] = (x[k] - input_offset_(i)) * input_scale_(i);
  }
}

double Mlp::forward_normalised(std::span<const double> x_hat) const {
  const int n_in = inputs();
  double y = b2_;
  for (int j = 0; j < hidden(); ++j) {
    double z = b1_(j);
    for (int i = 0; i < n_in; ++i) {
      z += w1_(j, i) * x_hat[static_cast<std::size_t>(i)];
    }
    y += w2_(j) * fast_tanh(z);
  }
  return y;
}

double Mlp::forward(std::span<const double> x) const {
  constexpr int kStackInputs = 8;
  double x_hat[kStackInputs];  // NOLINT(cppcoreguidelines-avoid-c-arrays): no allocation here
  const int n_in = inputs();
  if (n_in > kStackInputs) {
    return 0.0;
  }
  normalise(x, std::span<double>(x_hat, static_cast<std::size_t>(n_in)));
  return denormalise_output(
      forward_normalised(std::span<const double>(x_hat, static_cast<std::size_t>(n_in))));
}

double Mlp::gradient(std::span<const double> x_hat, Eigen::Ref<Eigen::VectorXd> grad) const {
  const int n_in = inputs();
  const int n_h = hidden();
  const int b1_at = n_h * n_in;
  const int w2_at = b1_at + n_h;
  double y = b2_;
  for (int j = 0; j < n_h; ++j) {
    double z = b1_(j);
    for (int i = 0; i < n_in; ++i) {
      z += w1_(j, i) * x_hat[static_cast<std::size_t>(i)];
    }
    const double h = fast_tanh(z);
    y += w2_(j) * h;
    const double dz = w2_(j) * (1.0 - h * h);  // d tanh(z)/dz = 1 − tanh²
    for (int i = 0; i < n_in; ++i) {
      grad(j * n_in + i) = dz * x_hat[static_cast<std::size_t>(i)];
    }
    grad(b1_at + j) = dz;
    grad(w2_at + j) = h;
  }
  grad(w2_at + n_h) = 1.0;
  return y;
}

Eigen::VectorXd Mlp::parameters() const {
  Eigen::VectorXd p(parameter_count());
  int k = 0;
  for (int j = 0; j < hidden(); ++j) {
    for (int i = 0; i < inputs(); ++i) {
      p(k++) = w1_(j, i);
    }
  }
  p.segment(k, hidden()) = b1_;
  k += hidden();
  p.segment(k, hidden()) = w2_;
  k += hidden();
  p(k) = b2_;
  return p;
}

void Mlp::set_parameters(const Eigen::VectorXd& p) {
  if (p.size() != parameter_count()) {
    throw std::invalid_argument("parameter vector has the wrong length");
  }
  int k = 0;
  for (int j = 0; j < hidden(); ++j) {
    for (int i = 0; i < inputs(); ++i) {
      w1_(j, i) = p(k++);
    }
  }
  b1_ = p.segment(k, hidden());
  k += hidden();
  w2_ = p.segment(k, hidden());
  k += hidden();
  b2_ = p(k);
}

void Mlp::initialise(Rng& rng) {
  // Nguyen–Widrow: random directions scaled to 0.7·H^(1/k), biases spread over [−β, β], so the
  // hidden units' active regions tile the normalised input box.
  const double beta = 0.7 * std::pow(static_cast<double>(hidden()), 1.0 / inputs());
  for (int j = 0; j < hidden(); ++j) {
    double norm = 0.0;
    for (int i = 0; i < inputs(); ++i) {
      w1_(j, i) = rng.uniform(-1.0, 1.0);
      norm += w1_(j, i) * w1_(j, i);
    }
    norm = std::sqrt(norm);
    if (norm > 0.0) {
      w1_.row(j) *= beta / norm;
    }
    b1_(j) = rng.uniform(-beta, beta);
    w2_(j) = rng.uniform(-0.5, 0.5);
  }
  b2_ = 0.0;
}

Mlp with_extra_input(const Mlp& net, double lo, double hi) {
  const int inputs = net.inputs();
  const int hidden = net.hidden();
  Mlp wide(inputs + 1, hidden);
  for (int i = 0; i < inputs; ++i) {
    wide.set_input_range(i, net.input_lo(i), net.input_hi(i));
  }
  wide.set_input_range(inputs, lo, hi);
  wide.set_output_range(net.output_lo(), net.output_hi());
  // [W1 row-major, b1, w2, b2]: each hidden unit's row gains a 0 at its end.
  const Eigen::VectorXd narrow = net.parameters();
  Eigen::VectorXd p = Eigen::VectorXd::Zero(wide.parameter_count());
  for (int j = 0; j < hidden; ++j) {
    p.segment(static_cast<Eigen::Index>(j) * (inputs + 1), inputs) =
        narrow.segment(static_cast<Eigen::Index>(j) * inputs, inputs);
  }
  p.tail(2 * hidden + 1) = narrow.tail(2 * hidden + 1);
  wide.set_parameters(p);
  return wide;
}

}  // namespace qbeam
