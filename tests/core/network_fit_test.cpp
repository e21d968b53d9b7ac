#include "qbeam/core/network_fit.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>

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

}  // namespace
}  // namespace qbeam
