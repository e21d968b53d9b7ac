#include "qbeam/core/network_fit.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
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

/// The fit's residuals and their Jacobian. The objective is |r|²/n with r = (the n samples'
/// errors, then √(decay·n/P)·p): mean squared error + decay·|p|²/P. The decay's P rows of the
/// Jacobian are that constant on the diagonal, so only the samples' rows are stored, and
/// Levenberg–Marquardt adds the decay to its damping (fit_levenberg_marquardt).
struct Residuals {
  Eigen::VectorXd data;      ///< the n samples' errors
  Eigen::MatrixXd jacobian;  ///< their rows: n × P
  double decay_root = 0.0;   ///< the decay rows' diagonal, √(decay·n/P)
};

/// Evaluates the residuals at the net's parameters `p` (and the samples' Jacobian when
/// `with_jacobian`); returns the objective.
double residuals(Mlp& net, const Problem& problem, const Eigen::VectorXd& p, Residuals& out,
                 bool with_jacobian) {
  const auto n = problem.x_hat.rows();
  const int p_count = net.parameter_count();
  out.decay_root = std::sqrt(problem.decay * static_cast<double>(n) / p_count);
  out.data.resize(n);
  if (with_jacobian) {
    out.jacobian.resize(n, p_count);
  }
  std::vector<double> row(static_cast<std::size_t>(problem.x_hat.cols()));
  Eigen::VectorXd grad(p_count);
  for (Eigen::Index k = 0; k < n; ++k) {
    for (Eigen::Index i = 0; i < problem.x_hat.cols(); ++i) {
      row[static_cast<std::size_t>(i)] = problem.x_hat(k, i);
    }
    const double y = with_jacobian ? net.gradient(row, grad) : net.forward_normalised(row);
    out.data(k) = y - problem.t_hat(k);
    if (with_jacobian) {
      out.jacobian.row(k) = grad.transpose();
    }
  }
  // Objective: mean squared error + decay·|p|²/P  ( = |r|²/n ).
  return (out.data.squaredNorm() + out.decay_root * out.decay_root * p.squaredNorm()) /
         static_cast<double>(n);
}

/// Levenberg–Marquardt's damped step δ: (JᵀJ + μI)δ = −Jᵀr with J = [J_d; d·I], that is
/// (J_dᵀJ_d + sI)δ = −g with s = d² + μ. With fewer samples than parameters it is solved in the
/// samples' space (Woodbury): δ = −(g − J_dᵀ(J_dJ_dᵀ + sI)⁻¹J_d g)/s, an n × n Cholesky.
class DampedSolver {
 public:
  DampedSolver(const Eigen::MatrixXd& jacobian, const Eigen::VectorXd& gradient)
      : jacobian_(jacobian), gradient_(gradient), in_samples_(jacobian.rows() < jacobian.cols()) {
    if (in_samples_) {
      gram_.noalias() = jacobian * jacobian.transpose();
      projected_.noalias() = jacobian * gradient;
    } else {
      gram_.noalias() = jacobian.transpose() * jacobian;
    }
  }

  /// The step for s = d² + μ (> 0).
  Eigen::VectorXd step(double s) {
    damped_ = gram_;
    damped_.diagonal().array() += s;
    cholesky_.compute(damped_);
    if (in_samples_) {
      return (jacobian_.transpose() * cholesky_.solve(projected_) - gradient_) / s;
    }
    return cholesky_.solve(-gradient_);
  }

 private:
  const Eigen::MatrixXd& jacobian_;
  const Eigen::VectorXd& gradient_;
  bool in_samples_;
  Eigen::MatrixXd gram_;
  Eigen::VectorXd projected_;
  Eigen::MatrixXd damped_;
  Eigen::LLT<Eigen::MatrixXd> cholesky_;
};

int fit_levenberg_marquardt(Mlp& net, const Problem& problem, int iterations) {
  Residuals current;
  Residuals trial_residuals;
  Eigen::VectorXd p = net.parameters();
  double loss = residuals(net, problem, p, current, true);
  double mu = 1e-3;  // MATLAB trainlm's initial μ
  int done = 0;
  for (; done < iterations; ++done) {
    const double decay_square = current.decay_root * current.decay_root;
    const Eigen::VectorXd gradient = current.jacobian.transpose() * current.data + decay_square * p;
    if (gradient.lpNorm<Eigen::Infinity>() < 1e-12 || loss < 1e-14) {
      break;
    }
    DampedSolver solver(current.jacobian, gradient);
    bool improved = false;
    while (mu < 1e10) {
      const Eigen::VectorXd candidate = p + solver.step(decay_square + mu);
      net.set_parameters(candidate);
      const double trial = residuals(net, problem, candidate, trial_residuals, false);
      if (std::isfinite(trial) && trial < loss) {
        mu = std::max(mu * 0.1, 1e-12);
        p = candidate;
        loss = residuals(net, problem, p, current, true);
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
  Residuals r;
  const auto n = static_cast<double>(problem.x_hat.rows());
  for (int epoch = 1; epoch <= epochs; ++epoch) {
    const Eigen::VectorXd p = net.parameters();
    residuals(net, problem, p, r, true);
    const Eigen::VectorXd g =
        2.0 / n * (r.jacobian.transpose() * r.data + r.decay_root * r.decay_root * p);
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

Mlp refit_network(const Mlp& net, double limit_rad, const NetworkParams& params,
                  double weight_decay, std::uint64_t seed, FitReport* report) {
  constexpr std::array<int, 3> kPoints{21, 15, 5};
  const int inputs = net.inputs();
  std::vector<int> points(static_cast<std::size_t>(inputs));
  Eigen::Index rows = 1;
  for (int i = 0; i < inputs; ++i) {
    points[static_cast<std::size_t>(i)] = kPoints[static_cast<std::size_t>(std::min(i, 2))];
    rows *= points[static_cast<std::size_t>(i)];
  }
  Eigen::MatrixXd x(rows, inputs);
  Eigen::VectorXd y(rows);
  std::vector<double> at(static_cast<std::size_t>(inputs));
  for (Eigen::Index row = 0; row < rows; ++row) {
    Eigen::Index rest = row;  // the row's grid point, the last input fastest
    for (int i = inputs - 1; i >= 0; --i) {
      const int n = points[static_cast<std::size_t>(i)];
      const auto k = static_cast<double>(rest % n);
      rest /= n;
      at[static_cast<std::size_t>(i)] =
          net.input_lo(i) + (net.input_hi(i) - net.input_lo(i)) * k / (n - 1);
      x(row, i) = at[static_cast<std::size_t>(i)];
    }
    y(row) = std::clamp(net.forward(at), -limit_rad, limit_rad);
  }
  Mlp refit(inputs, net.hidden());
  for (int i = 0; i < inputs; ++i) {
    refit.set_input_range(i, net.input_lo(i), net.input_hi(i));
  }
  refit.set_output_range(net.output_lo(), net.output_hi());
  NetworkParams fit = params;
  fit.weight_decay = weight_decay;
  const FitReport fitted = fit_network(refit, x, y, fit, seed);
  if (report != nullptr) {
    *report = fitted;
  }
  return refit;
}

}  // namespace qbeam
