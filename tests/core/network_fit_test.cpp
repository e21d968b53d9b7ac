#include "qbeam/core/network_fit.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <iostream>

namespace qbeam {
namespace {

struct Data {
  Eigen::MatrixXd x;
  Eigen::VectorXd y;
};

Data sine(int n) {
  Data d{Eigen::MatrixXd(n, 1), Eigen::VectorXd(n)};
  for (int i = 0; i < n; ++i) {
    d.x(i, 0) = -2.0 + 4.0 * i / (n - 1);
    d.y(i) = std::sin(1.5 * d.x(i, 0));
  }
  return d;
}

Mlp sine_net() {
  Mlp net(1, 8);
  net.set_input_range(0, -2.0, 2.0);
  net.set_output_range(-1.0, 1.0);
  return net;
}

TEST(NetworkFit, LevenbergMarquardtFitsAKnownFunction) {
  const Data d = sine(41);
  Mlp net = sine_net();
  NetworkParams params;
  params.weight_decay = 0.0;
  params.iterations = 200;
  const FitReport report = fit_network(net, d.x, d.y, params, 7);
  EXPECT_LT(report.rmse, 1e-3);
  // Between the samples too.
  EXPECT_NEAR(net.forward(std::array<double, 1>{0.33}), std::sin(1.5 * 0.33), 5e-3);
}

TEST(NetworkFit, AdamReducesTheErrorOfAKnownFunction) {
  const Data d = sine(41);
  Mlp untrained = sine_net();
  Rng rng(7);
  untrained.initialise(rng);
  double initial = 0.0;
  for (int i = 0; i < 41; ++i) {
    const double e = untrained.forward(std::array<double, 1>{d.x(i, 0)}) - d.y(i);
    initial += e * e / 41;
  }
  Mlp net = sine_net();
  NetworkParams params;
  params.trainer = Trainer::kAdam;
  params.iterations = 3000;
  params.learning_rate = 0.01;
  params.weight_decay = 0.0;
  const FitReport report = fit_network(net, d.x, d.y, params, 7);
  EXPECT_LT(report.rmse, 0.05);
  EXPECT_LT(report.rmse * report.rmse, initial / 10);
}

TEST(NetworkFit, SameSeedSameNetwork) {
  const Data d = sine(11);
  Mlp a = sine_net();
  Mlp b = sine_net();
  NetworkParams params;
  fit_network(a, d.x, d.y, params, 3);
  fit_network(b, d.x, d.y, params, 3);
  EXPECT_EQ(a.parameters(), b.parameters());
}

TEST(NetworkFit, RefusesMismatchedData) {
  Mlp net = sine_net();
  EXPECT_THROW(fit_network(net, Eigen::MatrixXd(3, 2), Eigen::VectorXd(3), NetworkParams{}, 1),
               std::invalid_argument);
  EXPECT_THROW(fit_network(net, Eigen::MatrixXd(0, 1), Eigen::VectorXd(0), NetworkParams{}, 1),
               std::invalid_argument);
}

/// The share of (hidden unit, grid point) pairs whose pre-activation is beyond ±2 (tanh' < 0.07).
double saturated_share(const Mlp& net) {
  int beyond = 0;
  int all = 0;
  for (int i = 0; i <= 40; ++i) {
    for (int j = 0; j <= 30; ++j) {
      const std::array<double, 2> x{net.input_lo(0) + (net.input_hi(0) - net.input_lo(0)) * i / 40,
                                    net.input_lo(1) + (net.input_hi(1) - net.input_lo(1)) * j / 30};
      std::array<double, 2> x_hat{};
      net.normalise(x, x_hat);
      const Eigen::VectorXd a =
          net.b1() + net.w1() * Eigen::Map<const Eigen::Vector2d>(x_hat.data());
      beyond += static_cast<int>((a.array().abs() > 2.0).count());
      all += static_cast<int>(a.size());
    }
  }
  return static_cast<double>(beyond) / all;
}

TEST(NetworkFit, ARefitKeepsThePolicyWithItsHiddenUnitsOutOfSaturation) {
  // A step-shaped policy over (position, velocity), as the table's is: full angle one way or the
  // other of a switching line, fitted without weight decay.
  constexpr double kLimit = 0.1;
  const auto policy = [](double x, double v) { return x + 0.5 * v > 0.2 ? -kLimit : kLimit; };
  Eigen::MatrixXd x(41 * 31, 2);
  Eigen::VectorXd y(x.rows());
  for (int i = 0, row = 0; i <= 40; ++i) {
    for (int j = 0; j <= 30; ++j, ++row) {
      x(row, 0) = 0.4 * i / 40;
      x(row, 1) = -0.15 + 0.3 * j / 30;
      y(row) = policy(x(row, 0), x(row, 1));
    }
  }
  Mlp steep(2, 10);
  steep.set_input_range(0, 0.0, 0.4);
  steep.set_input_range(1, -0.15, 0.15);
  steep.set_output_range(-kLimit, kLimit);
  NetworkParams params;
  params.weight_decay = 0.0;
  fit_network(steep, x, y, params, 11);
  FitReport report;
  const Mlp refit = refit_network(steep, kLimit, params, 0.1, 12, &report);
  ASSERT_EQ(refit.inputs(), 2);
  ASSERT_EQ(refit.hidden(), 10);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(refit.input_lo(i), steep.input_lo(i));
    EXPECT_EQ(refit.input_hi(i), steep.input_hi(i));
  }
  EXPECT_EQ(refit.output_lo(), steep.output_lo());
  EXPECT_EQ(refit.output_hi(), steep.output_hi());
  const double before = saturated_share(steep);
  const double after = saturated_share(refit);
  std::cout << "[          ] saturated " << before << " -> " << after << ", refit rmse "
            << report.rmse << " rad\n";
  EXPECT_LT(after, before / 2);
  EXPECT_LT(report.rmse, 0.3 * kLimit);
  // The same policy away from its switching line: the same side, most of the angle.
  for (Eigen::Index row = 0; row < x.rows(); ++row) {
    if (std::abs(x(row, 0) + 0.5 * x(row, 1) - 0.2) > 0.05) {
      const std::array<double, 2> at{x(row, 0), x(row, 1)};
      EXPECT_GT(refit.forward(at) * y(row), 0.5 * kLimit * kLimit) << at[0] << ", " << at[1];
    }
  }
  EXPECT_EQ(refit_network(steep, kLimit, params, 0.1, 12).parameters(), refit.parameters());
}

}  // namespace
}  // namespace qbeam
