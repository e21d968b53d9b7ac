#pragma once
/// @file The feed-forward network that approximates the policy (the paper's Fig. 4).

#include <Eigen/Core>
#include <span>

#include "qbeam/core/random.hpp"

namespace qbeam {

/// k inputs → one tanh hidden layer → one linear output, with min/max normalisation of inputs
/// and output stored in the network (as MATLAB's mapminmax): every input range maps to [−1, 1],
/// and so does the output range.
///
/// @f[ y = o_0 + o_s\,(b_2 + \textstyle\sum_j w_{2,j}\tanh(b_{1,j} + \sum_i W_{1,ji}\,\hat x_i)),
///     \quad \hat x_i = (x_i - c_i)\,s_i @f]
/// @note forward() is real-time safe: it allocates nothing.
class Mlp {
 public:
  Mlp() = default;
  Mlp(int inputs, int hidden);

  [[nodiscard]] int inputs() const { return static_cast<int>(w1_.cols()); }
  [[nodiscard]] int hidden() const { return static_cast<int>(w1_.rows()); }

  /// Maps input i's [lo, hi] onto [−1, 1].
  void set_input_range(int i, double lo, double hi);
  /// Maps the output's [lo, hi] onto [−1, 1].
  void set_output_range(double lo, double hi);
  [[nodiscard]] double input_lo(int i) const;
  [[nodiscard]] double input_hi(int i) const;
  [[nodiscard]] double output_lo() const { return output_offset_ - output_scale_; }
  [[nodiscard]] double output_hi() const { return output_offset_ + output_scale_; }

  /// Network output for raw inputs (inputs() values).
  [[nodiscard]] double forward(std::span<const double> x) const;
  /// Normalises raw inputs into `x_hat` (inputs() values).
  void normalise(std::span<const double> x, std::span<double> x_hat) const;
  /// Normalised output and its gradient with respect to every parameter, for normalised inputs.
  [[nodiscard]] double gradient(std::span<const double> x_hat,
                                Eigen::Ref<Eigen::VectorXd> grad) const;
  /// Normalised output for normalised inputs.
  [[nodiscard]] double forward_normalised(std::span<const double> x_hat) const;
  /// Maps a raw target to the normalised output scale and back.
  [[nodiscard]] double normalise_output(double y) const {
    return (y - output_offset_) / output_scale_;
  }
  [[nodiscard]] double denormalise_output(double y_hat) const {
    return output_offset_ + output_scale_ * y_hat;
  }

  /// Parameters flattened as [W1 row-major (hidden×inputs), b1, w2, b2].
  [[nodiscard]] int parameter_count() const { return hidden() * (inputs() + 2) + 1; }
  [[nodiscard]] Eigen::VectorXd parameters() const;
  void set_parameters(const Eigen::VectorXd& p);
  /// Nguyen–Widrow initialisation (what MATLAB's feed-forward nets use), seeded.
  void initialise(Rng& rng);

  [[nodiscard]] const Eigen::MatrixXd& w1() const { return w1_; }
  [[nodiscard]] const Eigen::VectorXd& b1() const { return b1_; }
  [[nodiscard]] const Eigen::VectorXd& w2() const { return w2_; }
  [[nodiscard]] double b2() const { return b2_; }

 private:
  Eigen::MatrixXd w1_;  ///< hidden × inputs
  Eigen::VectorXd b1_;
  Eigen::VectorXd w2_;
  double b2_ = 0.0;
  Eigen::VectorXd input_offset_;
  Eigen::VectorXd input_scale_;
  double output_offset_ = 0.0;
  double output_scale_ = 1.0;
};

/// `net` with one more input, last, mapped from [lo, hi], whose weights are all 0: it computes
/// what `net` did whatever that input is, and a refinement can then learn to use it.
Mlp with_extra_input(const Mlp& net, double lo, double hi);

}  // namespace qbeam
