#include "qbeam/core/mlp.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>

namespace qbeam {
namespace {

Mlp random_net(int inputs, int hidden, std::uint64_t seed) {
  Mlp net(inputs, hidden);
  Rng rng(seed);
  net.initialise(rng);
  Eigen::VectorXd p = net.parameters();
  for (Eigen::Index i = 0; i < p.size(); ++i) {
    p(i) += rng.uniform(-0.5, 0.5);  // make b2 and every weight non-trivial
  }
  net.set_parameters(p);
  return net;
}

TEST(Mlp, GradientMatchesFiniteDifferences) {
  Mlp net = random_net(2, 5, 3);
  const std::array<double, 2> x{0.3, -0.7};
  Eigen::VectorXd grad(net.parameter_count());
  EXPECT_DOUBLE_EQ(net.gradient(x, grad), net.forward_normalised(x));
  const Eigen::VectorXd p = net.parameters();
  constexpr double kH = 1e-6;
  for (Eigen::Index i = 0; i < p.size(); ++i) {
    Eigen::VectorXd plus = p;
    Eigen::VectorXd minus = p;
    plus(i) += kH;
    minus(i) -= kH;
    net.set_parameters(plus);
    const double y_plus = net.forward_normalised(x);
    net.set_parameters(minus);
    const double y_minus = net.forward_normalised(x);
    EXPECT_NEAR(grad(i), (y_plus - y_minus) / (2 * kH), 1e-8) << "parameter " << i;
  }
}

// The widened network computes what the narrow one did, whatever its new input, keeps every
// range, and its new input's weights are what a refinement then moves.
TEST(Mlp, AnExtraInputStartsWithNoWeight) {
  Mlp net = random_net(2, 5, 11);
  net.set_input_range(0, 0.0, 0.4);
  net.set_input_range(1, -0.15, 0.15);
  net.set_output_range(-0.1, 0.1);
  const Mlp wide = with_extra_input(net, -0.1, 0.1);
  ASSERT_EQ(wide.inputs(), 3);
  ASSERT_EQ(wide.hidden(), 5);
  EXPECT_EQ(wide.parameter_count(), net.parameter_count() + 5);
  EXPECT_DOUBLE_EQ(wide.input_lo(2), -0.1);
  EXPECT_DOUBLE_EQ(wide.input_hi(2), 0.1);
  EXPECT_DOUBLE_EQ(wide.input_hi(1), 0.15);
  EXPECT_DOUBLE_EQ(wide.output_lo(), -0.1);
  for (const double angle : {-0.1, 0.0, 0.07}) {
    const std::array<double, 2> x{0.31, -0.02};
    const std::array<double, 3> x3{0.31, -0.02, angle};
    EXPECT_DOUBLE_EQ(wide.forward(x3), net.forward(x)) << angle;
  }
  EXPECT_TRUE(wide.w1().col(2).isZero());
  EXPECT_EQ(wide.w1().leftCols(2), net.w1());
}

TEST(Mlp, ParametersRoundTrip) {
  const Mlp net = random_net(2, 4, 1);
  Mlp copy(2, 4);
  copy.set_parameters(net.parameters());
  const std::array<double, 2> x{0.1, 0.2};
  EXPECT_EQ(copy.forward_normalised(x), net.forward_normalised(x));
  EXPECT_THROW(copy.set_parameters(Eigen::VectorXd::Zero(3)), std::invalid_argument);
}

TEST(Mlp, NormalisationMapsRangesOntoMinusOneToOne) {
  Mlp net(1, 1);
  net.set_input_range(0, 0.0, 0.4);
  net.set_output_range(-0.35, 0.35);
  std::array<double, 1> x_hat{};
  net.normalise(std::array<double, 1>{0.4}, x_hat);
  EXPECT_DOUBLE_EQ(x_hat[0], 1.0);
  net.normalise(std::array<double, 1>{0.0}, x_hat);
  EXPECT_DOUBLE_EQ(x_hat[0], -1.0);
  EXPECT_DOUBLE_EQ(net.denormalise_output(1.0), 0.35);
  EXPECT_DOUBLE_EQ(net.normalise_output(-0.35), -1.0);
  EXPECT_DOUBLE_EQ(net.input_lo(0), 0.0);
  EXPECT_DOUBLE_EQ(net.input_hi(0), 0.4);
}

TEST(Mlp, ForwardIsTheDocumentedFormula) {
  Mlp net(1, 2);
  net.set_input_range(0, -1.0, 1.0);
  net.set_output_range(-2.0, 2.0);
  Eigen::VectorXd p(7);
  // W1 = [0.5; −1], b1 = [0.1, 0.2], w2 = [1, 2], b2 = 0.3
  p << 0.5, -1.0, 0.1, 0.2, 1.0, 2.0, 0.3;
  net.set_parameters(p);
  const double x = 0.4;
  const double expected = 2.0 * (0.3 + std::tanh(0.1 + 0.5 * x) + 2.0 * std::tanh(0.2 - x));
  EXPECT_NEAR(net.forward(std::array<double, 1>{x}), expected, 1e-14);
}

}  // namespace
}  // namespace qbeam
