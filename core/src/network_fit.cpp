#include "qbeam/core/network_fit.hpp"

#include <Eigen/Cholesky>
#include <cmath>
#include <stdexcept>
#include <vector>

namespace qbeam {
namespace {

struct Problem {
  Eigen::MatrixXd x_hat;  ///< normalised inputs, rows = samples
  Eigen::VectorXd t_hat;  ///< normalised targets
  double decay = 0.0;     ///< weight on |p|²/P
};

/// Residuals r (samples, then one per parameter for the decay) and optionally their Jacobian.
double residuals(Mlp& net, const Problem& problem, Eigen::VectorXd& r, Eigen::MatrixXd* jacobian) {
  const auto n = problem.x_hat.rows();
  const int p_count = net.parameter_count();
  const Eigen::VectorXd p = net.parameters();
  const double decay_root = std::sqrt(problem.decay * static_cast<double>(n) / p_count);
  r.resize(n + p_count);
  if (jacobian != nullptr) {
    jacobian->setZero(n + p_count, p_count);
  }
  std::vector<double> row(static_cast<std::size_t>(problem.x_hat.cols()));
  Eigen::VectorXd grad(p_count);
  for (Eigen::Index k = 0; k < n; ++k) {
    for (Eigen::Index i = 0; i < problem.x_hat.cols(); ++i) {
      row[static_cast<std::size_t>(i)] = problem.x_hat(k, i);
    }
    const double y = net.gradient(row, grad);
    r(k) = y - problem.t_hat(k);
    if (jacobian != nullptr) {
      jacobian->row(k) = grad.transpose();
    }
  }
  r.tail(p_count) = decay_root * p;
  if (jacobian != nullptr) {
    jacobian->bottomRows(p_count).diagonal().setConstant(decay_root);
  }
  // Objective: mean squared error + decay·|p|²/P  ( = |r|²/n ).
  return r.squaredNorm() / static_cast<double>(n);
}

int fit_levenberg_marquardt(Mlp& net, const Problem& problem, int iterations) {
  Eigen::VectorXd r;
  Eigen::VectorXd r_trial;
  Eigen::MatrixXd jacobian;
  double loss = residuals(net, problem, r, &jacobian);
  double mu = 1e-3;  // MATLAB trainlm's initial μ
  int done = 0;
  for (; done < iterations; ++done) {
    const Eigen::MatrixXd jtj = jacobian.transpose() * jacobian;
    const Eigen::VectorXd jtr = jacobian.transpose() * r;
    if (jtr.lpNorm<Eigen::Infinity>() < 1e-12 || loss < 1e-14) {
      break;
    }
    const Eigen::VectorXd p = net.parameters();
    bool improved = false;
    while (mu < 1e10) {
      Eigen::MatrixXd damped = jtj;
      damped.diagonal().array() += mu;
      const Eigen::VectorXd delta = damped.ldlt().solve(-jtr);
      net.set_parameters(p + delta);
      const double trial = residuals(net, problem, r_trial, nullptr);
      if (std::isfinite(trial) && trial < loss) {
        mu = std::max(mu * 0.1, 1e-12);
        loss = residuals(net, problem, r, &jacobian);
        improved = true;
        break;
      }
      mu *= 10.0;
    }
    if (!improved) {
      net.set_parameters(p);
      break;
    }
  }
  return done;
}

int fit_adam(Mlp& net, const Problem& problem, int epochs, double learning_rate) {
  constexpr double kBeta1 = 0.9;
  constexpr double kBeta2 = 0.999;
  constexpr double kEps = 1e-8;
  const int p_count = net.parameter_count();
  Eigen::VectorXd m = Eigen::VectorXd::Zero(p_count);
  Eigen::VectorXd v = Eigen::VectorXd::Zero(p_count);
  Eigen::VectorXd r;
  Eigen::MatrixXd jacobian;
  const auto n = static_cast<double>(problem.x_hat.rows());
  for (int epoch = 1; epoch <= epochs; ++epoch) {
    residuals(net, problem, r, &jacobian);
    const Eigen::VectorXd g = 2.0 / n * (jacobian.transpose() * r);
    m = kBeta1 * m + (1.0 - kBeta1) * g;
    v = kBeta2 * v + (1.0 - kBeta2) * g.cwiseProduct(g);
    const double c1 = 1.0 - std::pow(kBeta1, epoch);
    const double c2 = 1.0 - std::pow(kBeta2, epoch);
    const Eigen::VectorXd step =
        learning_rate * (m / c1).array() / ((v / c2).array().sqrt() + kEps);
    net.set_parameters(net.parameters() - step);
  }
  return epochs;
}

}  // namespace

FitReport fit_network(Mlp& net, const Eigen::MatrixXd& inputs, const Eigen::VectorXd& targets,
                      const NetworkParams& params, std::uint64_t seed) {
  if (inputs.rows() == 0 || inputs.rows() != targets.size() || inputs.cols() != net.inputs()) {
    throw std::invalid_argument("fit_network: inputs and targets do not match the network");
  }
  Problem problem;
  problem.decay = params.weight_decay;
  problem.x_hat.resize(inputs.rows(), inputs.cols());
  problem.t_hat.resize(targets.size());
  std::vector<double> raw(static_cast<std::size_t>(inputs.cols()));
  std::vector<double> normalised(raw.size());
  for (Eigen::Index k = 0; k < inputs.rows(); ++k) {
    for (Eigen::Index i = 0; i < inputs.cols(); ++i) {
      raw[static_cast<std::size_t>(i)] = inputs(k, i);
    }
    net.normalise(raw, normalised);
    for (Eigen::Index i = 0; i < inputs.cols(); ++i) {
      problem.x_hat(k, i) = normalised[static_cast<std::size_t>(i)];
    }
    problem.t_hat(k) = net.normalise_output(targets(k));
  }
  Rng rng(seed);
  net.initialise(rng);

  FitReport report;
  report.iterations = params.trainer == Trainer::kLevenbergMarquardt
                          ? fit_levenberg_marquardt(net, problem, params.iterations)
                          : fit_adam(net, problem, params.iterations, params.learning_rate);
  double squared = 0.0;
  for (Eigen::Index k = 0; k < inputs.rows(); ++k) {
    for (Eigen::Index i = 0; i < inputs.cols(); ++i) {
      raw[static_cast<std::size_t>(i)] = inputs(k, i);
    }
    const double error = net.forward(raw) - targets(k);
    squared += error * error;
    report.max_abs_error = std::max(report.max_abs_error, std::abs(error));
  }
  report.rmse = std::sqrt(squared / static_cast<double>(inputs.rows()));
  return report;
}

}  // namespace qbeam
