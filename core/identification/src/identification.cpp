// System identification: the excitation, and the fit (docs/MODEL.md, "Identification").
//
// The model is fitted by simulating it over the record in pieces (multiple shooting): the servo
// runs through the whole record from the commands, while each piece's ball starts from a state
// of its own, fitted to that piece (position and velocity: two nuisance parameters per piece, so
// that an error in one piece does not grow into the next). Levenberg–Marquardt then moves the
// plant's parameters, with a Jacobian by finite differences from which the start states'
// directions are projected out (variable projection), and re-fits the start states at every
// trial point.
#include "qbeam/core/identification.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>

namespace qbeam {

Excitation::Excitation(const ExcitationParams& params, const BallBeamParams& nominal,
                       const SensorParams& sensor)
    : params_(params),
      lqr_(LqrParams{}, nominal, sensor, params.period_s, 0.5 * nominal.beam_length_m,
           nominal.angle_limit_rad),
      estimator_(EstimatorParams{}),
      random_(derive_seed(params.seed, 0x1de4)),
      middle_m_(0.5 * nominal.beam_length_m),
      limit_rad_(nominal.angle_limit_rad) {}

int Excitation::periods() const {
  return static_cast<int>(std::lround(params_.duration_s / params_.period_s));
}

double Excitation::centre(const Measurement& measurement) {
  const Observation obs = estimator_.update(measurement);
  const double x = measurement.position_m;
  const bool near = std::abs(x - middle_m_) <= params_.centre_tolerance_m;
  rested_periods_ = near ? rested_periods_ + 1 : 0;
  // A ball that stays put away from the middle: the beam turns less than the LQR thinks.
  window_min_m_ = window_periods_ == 0 ? x : std::min(window_min_m_, x);
  window_max_m_ = window_periods_ == 0 ? x : std::max(window_max_m_, x);
  window_all_near_ = (window_periods_ == 0 || window_all_near_) && near;
  if (++window_periods_ >=
      static_cast<int>(std::lround(params_.centre_rest_s / params_.period_s))) {
    // At rest (or creeping within the tolerance's width) but not all of it near the middle.
    const bool at_rest = window_max_m_ - window_min_m_ <= params_.centre_tolerance_m;
    if (at_rest && !window_all_near_) {
      boost_ = std::min(boost_ * params_.centre_boost, params_.centre_max_boost);
    }
    window_periods_ = 0;
  }
  return std::clamp(boost_ * lqr_.update(obs, params_.period_s), -limit_rad_, limit_rad_);
}

bool Excitation::centred() const {
  return static_cast<double>(rested_periods_) * params_.period_s >= params_.centre_rest_s;
}

int Excitation::centre_timeout_periods() const {
  return static_cast<int>(std::ceil(params_.centre_timeout_s / params_.period_s));
}

double Excitation::command(const Measurement& measurement) {
  const Observation obs = estimator_.update(measurement);
  const double base = boost_ * lqr_.update(obs, params_.period_s);
  step_left_s_ -= params_.period_s;
  if (step_left_s_ <= 0.0) {
    // Full steps (the servo's lag and rate limit, the viscous friction), a fifth of one and
    // none (a slow ball that stops: the rolling and the breakaway friction), a third each.
    const double draw = random_.uniform01();
    const double size = draw < 1.0 / 3.0 ? 1.0 : draw < 2.0 / 3.0 ? 0.2 : 0.0;
    step_rad_ = (random_.uniform01() < 0.5 ? -size : size) * params_.amplitude_rad;
    step_left_s_ = random_.uniform(params_.hold_min_s, params_.hold_max_s);
  }
  // Far out, only the steps that bring the ball back are kept: the LQR wins the way home.
  const double away = measurement.position_m - middle_m_;
  const bool out = std::abs(away) > params_.excursion_m;
  const double step = out && step_rad_ * away > 0.0 ? 0.0 : step_rad_;
  return std::clamp(base + step, -limit_rad_, limit_rad_);
}

IdentRecord record_excitation(const ExcitationParams& params, const BallBeamParams& truth,
                              const SensorParams& sensor, double level_offset_rad,
                              std::uint64_t seed, double command_gain) {
  SimulatedRig rig(truth, sensor, seed);
  rig.place_ball(0.5 * truth.beam_length_m);
  Excitation excitation(params, truth, sensor);
  IdentRecord record;
  record.period_s = params.period_s;
  const int n = excitation.periods();
  record.position_m.reserve(static_cast<std::size_t>(n));
  record.command_rad.reserve(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    const Measurement m = rig.measure();
    const double u = excitation.command(m);
    record.position_m.push_back(m.position_m);
    record.command_rad.push_back(u);
    rig.advance(params.period_s, command_gain * u + level_offset_rad);
  }
  return record;
}

namespace {

// The fitted vector, each in a scale of its typical size so that the steps are comparable.
enum Index : int {
  kOffset,
  kLag,
  kRate,
  kViscous,
  kCoulomb,
  kBreakawayExtra,
  kDelay,
  kGain,
  kCount
};
constexpr std::array<double, kCount> kScale{
    1.0 * kRadPerDeg, 0.01, 50.0 * kRadPerDeg, 1.0, 0.05, 0.05, 0.01, 0.05};
/// The longest transport delay the fit considers.
constexpr double kMaxDelay_s = 0.2;

using Theta = Eigen::Matrix<double, kCount, 1>;
/// The finite-difference steps, in scales: a first descent with steps large enough to see past a
/// single stick or slip, then a finer one from where it ended.
constexpr std::array<double, 2> kDeltas{0.05, 0.01};

struct Piece {
  std::size_t begin = 0;
  std::size_t end = 0;   ///< one past the last row
  std::size_t lead = 0;  ///< rows its start state is fitted to (all of a fitted piece)
  double x0_m = 0.0;
  double v0_m_s = 0.0;
};

Theta theta_of(const BallBeamParams& p, double offset_rad, double delay_s) {
  Theta t;
  t[kOffset] = offset_rad;
  t[kDelay] = delay_s;
  t[kGain] = 1.0;
  t[kLag] = p.servo_time_constant_s;
  t[kRate] = p.servo_rate_limit_rad_s;
  t[kViscous] = p.viscous_friction_per_s;
  t[kCoulomb] = p.coulomb_friction_m_s2;
  t[kBreakawayExtra] = std::max(p.breakaway_friction_m_s2 - p.coulomb_friction_m_s2, 0.0);
  return t;
}

/// Keeps each parameter where the model is defined.
Theta feasible(Theta t) {
  t[kLag] = std::clamp(t[kLag], 0.0, 2.0);
  t[kRate] = std::clamp(t[kRate], 1.0 * kRadPerDeg, 5000.0 * kRadPerDeg);
  t[kViscous] = std::clamp(t[kViscous], 0.0, 100.0);
  t[kCoulomb] = std::clamp(t[kCoulomb], 0.0, 10.0);
  t[kBreakawayExtra] = std::clamp(t[kBreakawayExtra], 0.0, 10.0);
  t[kDelay] = std::clamp(t[kDelay], 0.0, kMaxDelay_s);
  t[kGain] = std::clamp(t[kGain], 0.1, 10.0);
  return t;
}

BallBeamParams params_of(BallBeamParams p, const Theta& t) {
  // The fit integrates with fixed RK4 steps. With the event integrator it went wrong on the
  // seed-11 record of identification_test (breakaway 5.9 against 18 cm/s², lag 0.075 against
  // 0.07 s). Likely reason, not proven: its step sizes follow the parameters, so its output is
  // only piecewise smooth in them, and the Jacobian here is by finite differences.
  p.integrator = Integrator::kRk4;
  p.servo_time_constant_s = t[kLag];
  p.servo_rate_limit_rad_s = t[kRate];
  p.viscous_friction_per_s = t[kViscous];
  p.coulomb_friction_m_s2 = t[kCoulomb];
  p.breakaway_friction_m_s2 = t[kCoulomb] + t[kBreakawayExtra];
  return p;
}

class Fit {
 public:
  Fit(const IdentRecord& record, const BallBeamParams& base, const IdentifyOptions& options)
      : record_(record), base_(base), cancelled_(options.cancelled), fits_gain_(options.fit_gain) {}
  [[nodiscard]] bool cancelled() const { return cancelled_ && cancelled_(); }
  /// Whether the command's gain is fitted (IdentifyOptions::fit_gain) or held at 1.
  [[nodiscard]] bool fits_gain() const { return fits_gain_; }

  /// The servo's state at every row under `t`, and whether its rate limit ever held it.
  void run_servo(const Theta& t) {
    BallBeamModel model(params_of(base_, t));
    model.set_state(
        {0.5 * base_.beam_length_m, 0.0, t[kGain] * record_.command_rad.front() + t[kOffset], 0.0});
    angle_.resize(rows());
    rate_.resize(rows());
    rate_bound_ = false;
    peak_rate_ = 0.0;
    for (std::size_t k = 0; k < rows(); ++k) {
      angle_[k] = model.state().angle_rad;
      rate_[k] = model.state().angle_rate_rad_s;
      advance_row(model, t, k, [&](const BallBeamModel& m) {
        peak_rate_ = std::max(peak_rate_, std::abs(m.state().angle_rate_rad_s));
      });
    }
    rate_bound_ = peak_rate_ >= 0.999 * params_of(base_, t).servo_rate_limit_rad_s;
  }

  /// The piece simulated from its start state: positions for its rows, into `out`.
  void simulate(const Theta& t, const Piece& piece, double x0, double v0, double* out) const {
    BallBeamModel model(params_of(base_, t));
    model.set_state({x0, v0, angle_[piece.begin], rate_[piece.begin]});
    for (std::size_t k = piece.begin; k < piece.end; ++k) {
      out[k - piece.begin] = model.state().position_m;
      advance_row(model, t, k, [](const BallBeamModel&) {});
    }
  }

  /// How the piece's rows move with its start position and velocity (finite differences from
  /// `y`, the piece simulated from its start state); `y1` is scratch of the piece's length.
  [[nodiscard]] Eigen::MatrixX2d start_jacobian(const Theta& t, const Piece& piece,
                                                const Eigen::VectorXd& y,
                                                Eigen::VectorXd& y1) const {
    constexpr double kDx = 1e-4;
    constexpr double kDv = 1e-3;
    Eigen::MatrixX2d j(y.size(), 2);
    simulate(t, piece, piece.x0_m + kDx, piece.v0_m_s, y1.data());
    j.col(0) = (y1 - y) / kDx;
    simulate(t, piece, piece.x0_m, piece.v0_m_s + kDv, y1.data());
    j.col(1) = (y1 - y) / kDv;
    return j;
  }

  /// Fits the piece's start state to its first `lead` rows: Gauss–Newton, each step shortened
  /// until it lowers the cost (a ball that sticks makes the map from start to path uneven).
  void fit_start(const Theta& t, Piece& piece) const {
    const auto lead = static_cast<Eigen::Index>(piece.lead);
    const auto n = static_cast<Eigen::Index>(piece.end - piece.begin);
    Eigen::VectorXd y(n);
    Eigen::VectorXd y1(n);
    const Eigen::Map<const Eigen::VectorXd> measured(&record_.position_m[piece.begin], lead);
    auto cost = [&](double x0, double v0) {
      simulate(t, piece, x0, v0, y1.data());
      return (measured - y1.head(lead)).squaredNorm();
    };
    for (int iteration = 0; iteration < 6; ++iteration) {
      simulate(t, piece, piece.x0_m, piece.v0_m_s, y.data());
      const Eigen::VectorXd r = measured - y.head(lead);
      const double now = r.squaredNorm();
      const Eigen::MatrixX2d j = start_jacobian(t, piece, y, y1).topRows(lead);
      const Eigen::Matrix2d a = j.transpose() * j + 1e-9 * Eigen::Matrix2d::Identity();
      Eigen::Vector2d d = a.ldlt().solve(j.transpose() * r);
      bool lowered = false;
      for (int halving = 0; halving < 6 && !lowered; ++halving, d *= 0.5) {
        const double x0 = std::clamp(piece.x0_m + d[0], 0.0, base_.beam_length_m);
        const double v0 = std::clamp(piece.v0_m_s + d[1], -2.0, 2.0);
        if (cost(x0, v0) < now) {
          piece.x0_m = x0;
          piece.v0_m_s = v0;
          lowered = true;
        }
      }
      if (!lowered || d.squaredNorm() < 1e-14) {
        break;
      }
    }
  }

  /// Residuals (simulated − measured) of `pieces` over their rows, start states fitted when
  /// `refit`; their sum of squares.
  double residuals(const Theta& t, std::vector<Piece>& pieces, bool refit, Eigen::VectorXd& r) {
    run_servo(t);
    std::size_t total = 0;
    for (const auto& p : pieces) {
      total += p.end - p.begin;
    }
    r.resize(static_cast<Eigen::Index>(total));
    std::size_t at = 0;
    std::vector<double> y;
    for (auto& p : pieces) {
      if (refit) {
        fit_start(t, p);
      }
      y.resize(p.end - p.begin);
      simulate(t, p, p.x0_m, p.v0_m_s, y.data());
      for (std::size_t k = 0; k < y.size(); ++k) {
        r[static_cast<Eigen::Index>(at + k)] = y[k] - record_.position_m[p.begin + k];
      }
      at += y.size();
    }
    return r.squaredNorm();
  }

  [[nodiscard]] std::size_t rows() const { return record_.position_m.size(); }
  [[nodiscard]] double measured(std::size_t row) const { return record_.position_m[row]; }
  [[nodiscard]] bool rate_bound() const { return rate_bound_; }
  /// The fastest the servo moved in the last run_servo().
  [[nodiscard]] double peak_rate() const { return peak_rate_; }

 private:
  /// Row k's period, with the input the plant saw in it: with a transport delay D the commands
  /// arrive D late, so the period starts on the command of the row D earlier and switches to the
  /// next one D mod T into it (a delay before the plant and one after it, in the sensor, give the
  /// same record; the fit takes the sum of both). Fixed RK4 steps of at most step_s, each
  /// followed by `after_step(model)`.
  template <class AfterStep>
  void advance_row(BallBeamModel& model, const Theta& t, std::size_t k,
                   AfterStep&& after_step) const {
    const double period = record_.period_s;
    const double whole = std::floor(t[kDelay] / period);
    const double into = std::clamp(t[kDelay] - whole * period, 0.0, period);
    const auto row = static_cast<std::ptrdiff_t>(k) - static_cast<std::ptrdiff_t>(whole);
    const auto last = static_cast<std::ptrdiff_t>(rows()) - 1;
    auto input = [&](std::ptrdiff_t r) {
      // Eq. I1: the beam's angle for a command u is gain * u + offset.
      return t[kGain] * record_.command_rad[static_cast<std::size_t>(
                            std::clamp<std::ptrdiff_t>(r, 0, last))] +
             t[kOffset];
    };
    const std::array<std::pair<double, double>, 2> parts{
        {{into, input(row - 1)}, {period - into, input(row)}}};
    for (const auto& [duration, command] : parts) {
      if (duration <= 1e-12) {
        continue;
      }
      const int steps = model.steps_for(duration);
      const double h = duration / steps;
      for (int i = 0; i < steps; ++i) {
        model.step(h, command);
        after_step(std::as_const(model));
      }
    }
  }

  const IdentRecord& record_;
  BallBeamParams base_;
  const std::function<bool()>& cancelled_;
  bool fits_gain_ = false;
  std::vector<double> angle_;
  std::vector<double> rate_;
  bool rate_bound_ = false;
  double peak_rate_ = 0.0;
};

/// Pieces of `rows_per` rows over [begin, end), each started from its first readings.
std::vector<Piece> pieces_over(const IdentRecord& record, std::size_t begin, std::size_t end,
                               std::size_t rows_per, std::size_t lead) {
  std::vector<Piece> out;
  for (std::size_t b = begin; b + rows_per <= end; b += rows_per) {
    Piece p{b, b + rows_per, std::min(lead, rows_per)};
    // The start: the first reading, and the slope of the first five.
    const std::size_t n = std::min<std::size_t>(5, rows_per);
    double mean_t = 0.0;
    double mean_x = 0.0;
    for (std::size_t k = 0; k < n; ++k) {
      mean_t += static_cast<double>(k) * record.period_s / static_cast<double>(n);
      mean_x += record.position_m[b + k] / static_cast<double>(n);
    }
    double sxy = 0.0;
    double sxx = 0.0;
    for (std::size_t k = 0; k < n; ++k) {
      const double dt = static_cast<double>(k) * record.period_s - mean_t;
      sxy += dt * (record.position_m[b + k] - mean_x);
      sxx += dt * dt;
    }
    p.v0_m_s = sxx > 0.0 ? sxy / sxx : 0.0;
    p.x0_m = mean_x - p.v0_m_s * mean_t;
    out.push_back(p);
  }
  return out;
}

/// The residuals' Jacobian over the parameters with each piece's start state projected out
/// (variable projection): how the residuals move when the parameters do and every start state is
/// re-fitted. `r` holds the residuals at `t` and `pieces`. A parameter that moves nothing is not
/// `free`.
Eigen::MatrixXd projected_jacobian(Fit& fit, const Theta& t, std::vector<Piece>& pieces,
                                   const Eigen::VectorXd& r, double step, bool fit_delay,
                                   std::array<bool, kCount>& free) {
  Eigen::MatrixXd j(r.size(), kCount);
  Eigen::VectorXd r1;
  for (int i = 0; i < kCount; ++i) {
    if ((i == kDelay && !fit_delay) || (i == kGain && !fit.fits_gain())) {  // held where it is
      j.col(i).setZero();
      free[static_cast<std::size_t>(i)] = false;
      continue;
    }
    const double delta = step * kScale[static_cast<std::size_t>(i)];
    Theta ti = t;
    ti[i] += delta;
    fit.residuals(ti, pieces, false, r1);
    j.col(i) = (r1 - r) / delta;
    free[static_cast<std::size_t>(i)] = j.col(i).squaredNorm() > 0.0;
  }
  fit.run_servo(t);
  Eigen::Index at = 0;
  for (const auto& p : pieces) {
    const auto n = static_cast<Eigen::Index>(p.end - p.begin);
    Eigen::VectorXd y0(n);
    Eigen::VectorXd y1(n);
    fit.simulate(t, p, p.x0_m, p.v0_m_s, y0.data());
    const Eigen::MatrixX2d jn = fit.start_jacobian(t, p, y0, y1);
    auto block = j.middleRows(at, n);
    const Eigen::MatrixXd coef = (jn.transpose() * jn + 1e-12 * Eigen::Matrix2d::Identity())
                                     .ldlt()
                                     .solve(jn.transpose() * block);
    block -= jn * coef;
    at += n;
  }
  return j;
}

struct Descent {
  Theta t;
  std::vector<Piece> pieces;
  Eigen::VectorXd r;
  double cost = 0.0;
  int iterations = 0;
};

/// Levenberg–Marquardt from `t`, in scaled units, once per finite-difference step of kDeltas;
/// the transport delay stays where `start` has it unless `fit_delay`.
Descent descend(Fit& fit, const Theta& start, std::vector<Piece> pieces, int max_iterations,
                bool fit_delay) {
  Descent d{start, std::move(pieces), {}, 0.0, 0};
  d.cost = fit.residuals(d.t, d.pieces, true, d.r);
  std::array<bool, kCount> free{};
  for (const double fd_step : kDeltas) {
    double lambda = 1e-2;
    for (int iteration = 0; iteration < max_iterations; ++iteration) {
      if (fit.cancelled()) {
        throw IdentificationCancelled();
      }
      ++d.iterations;
      Eigen::MatrixXd js = projected_jacobian(fit, d.t, d.pieces, d.r, fd_step, fit_delay, free);
      for (int i = 0; i < kCount; ++i) {
        js.col(i) *= kScale[static_cast<std::size_t>(i)];
      }
      const Eigen::MatrixXd a = js.transpose() * js;
      const Eigen::VectorXd g = js.transpose() * d.r;
      bool improved = false;
      for (int attempt = 0; attempt < 8 && !improved; ++attempt) {
        Eigen::MatrixXd damped = a;
        for (int i = 0; i < kCount; ++i) {
          damped(i, i) += lambda * (a(i, i) + 1e-12);
          if (!free[static_cast<std::size_t>(i)]) {  // a parameter the record does not move
            damped.row(i).setZero();
            damped.col(i).setZero();
            damped(i, i) = 1.0;
          }
        }
        const Eigen::VectorXd step = damped.ldlt().solve(-g);
        Theta trial = d.t;
        for (int i = 0; i < kCount; ++i) {
          if (free[static_cast<std::size_t>(i)]) {
            trial[i] += step[i] * kScale[static_cast<std::size_t>(i)];
          }
        }
        trial = feasible(trial);
        std::vector<Piece> trial_pieces = d.pieces;
        Eigen::VectorXd trial_r;
        const double trial_cost = fit.residuals(trial, trial_pieces, true, trial_r);
        if (trial_cost < d.cost) {
          improved = true;
          const double gain = (d.cost - trial_cost) / d.cost;
          d.t = trial;
          d.pieces = std::move(trial_pieces);
          d.r = std::move(trial_r);
          d.cost = trial_cost;
          lambda = std::max(lambda / 3.0, 1e-7);
          if (gain < 1e-6) {
            iteration = max_iterations;  // converged
          }
        } else {
          lambda *= 4.0;
        }
      }
      if (!improved) {
        break;
      }
    }
  }
  return d;
}

double rms(const Eigen::VectorXd& r) {
  return r.size() > 0 ? std::sqrt(r.squaredNorm() / static_cast<double>(r.size())) : 0.0;
}

/// The lowest-cost descent from `first` and from the non-smooth parameters moved to where they
/// bind, the transport delay held at `first`'s; its iterations count every descent's.
Descent best_descent(Fit& fit, const Theta& first, const std::vector<Piece>& pieces,
                     int max_iterations) {
  int total = 0;
  // The non-smooth parameters give no gradient where the model never reaches them: a rate limit
  // above every rate the record asks for, a breakaway the ball never meets. The fit starts from
  // the initial values and from each of these moved to where it binds (a rate limit at half, a
  // breakaway at twice the excess), and keeps the lowest cost.
  std::vector<Theta> starts{first, first, first};
  starts[1][kRate] *= 0.5;
  starts[2][kRate] *= 0.5;
  starts[2][kBreakawayExtra] = 2.0 * std::max(first[kBreakawayExtra], kScale[kBreakawayExtra]);
  Descent best;
  best.cost = std::numeric_limits<double>::infinity();
  for (const Theta& start : starts) {
    Descent d = descend(fit, start, pieces, max_iterations, false);
    total += d.iterations;
    if (d.cost < best.cost) {
      best = std::move(d);
    }
  }
  // A rate limit the best fit never reaches may still be the rig's, hidden by a longer lag: try
  // it once where it just binds.
  fit.run_servo(best.t);
  if (!fit.rate_bound()) {
    Theta probe = best.t;
    probe[kRate] = 0.9 * fit.peak_rate();
    Descent d = descend(fit, feasible(probe), best.pieces, max_iterations, false);
    total += d.iterations;
    if (d.cost < best.cost) {
      best = std::move(d);
    }
  }
  best.iterations = total;
  return best;
}

/// The residuals' degrees of freedom: rows less the fitted parameters (the delay and the gain
/// only when they are fitted) and each piece's start position and velocity.
double residual_dof(const Fit& fit, std::size_t rows, std::size_t pieces, bool with_delay) {
  return static_cast<double>(rows) - static_cast<double>(kCount) + (with_delay ? 0.0 : 1.0) +
         (fit.fits_gain() ? 0.0 : 1.0) - 2.0 * static_cast<double>(pieces);
}

/// The transport delay, tested: descents with it free, from `best` (the best fit without it)
/// and from there with one period of delay taken out of the servo's lag (where the lag took the
/// delay in, the descent from `best` alone can stay in its minimum: one emulated-Uno record did).
/// Those may also leave a minimum of the other parameters (seed 7 of docs/MODEL.md's table, a
/// record without a delay, did), so their point with the delay put back at `first`'s, descended
/// with it held, replaces `best` when lower. The delay is kept (`found`) only when it explains
/// more than one more parameter would by chance: the drop in the residual's sum of squares over
/// the noise variance (`statistic`), chi-squared with one degree of freedom, beyond its 0.1 %
/// point 10.83. The descent returned counts every descent's iterations.
Descent with_delay_tested(Fit& fit, Descent best, const Theta& first, double period_s,
                          int max_iterations, double& statistic, bool& found) {
  Descent delayed = descend(fit, best.t, best.pieces, max_iterations, true);
  Theta shifted = best.t;
  shifted[kDelay] += period_s;
  shifted[kLag] = std::max(shifted[kLag] - period_s, 0.2 * shifted[kLag]);
  Descent other = descend(fit, feasible(shifted), best.pieces, max_iterations, true);
  int iterations = best.iterations + delayed.iterations + other.iterations;
  if (other.cost < delayed.cost) {
    delayed = std::move(other);
  }
  Theta held = delayed.t;
  held[kDelay] = first[kDelay];
  Descent undelayed = descend(fit, feasible(held), delayed.pieces, max_iterations, false);
  iterations += undelayed.iterations;
  if (undelayed.cost < best.cost) {
    best = std::move(undelayed);
  }
  const double dof =
      residual_dof(fit, static_cast<std::size_t>(delayed.r.size()), delayed.pieces.size(), true);
  const double noise2 = delayed.cost / std::max(dof, 1.0);
  constexpr double kChiSquared1 = 10.83;
  statistic = noise2 > 0.0 ? std::max((best.cost - delayed.cost) / noise2, 0.0) : 0.0;
  found = statistic > kChiSquared1;
  Descent kept = found ? std::move(delayed) : std::move(best);
  kept.iterations = iterations;
  return kept;
}

/// One standard deviation of each parameter from the projected Jacobian's curvature and the
/// residual variance `s2`; infinite for a parameter that is not free.
std::array<double, kCount> sigmas(const Eigen::MatrixXd& jp, const std::array<bool, kCount>& free,
                                  double s2) {
  Eigen::MatrixXd a = jp.transpose() * jp;
  for (int i = 0; i < kCount; ++i) {
    if (!free[static_cast<std::size_t>(i)] || a(i, i) <= 0.0) {
      a.row(i).setZero();
      a.col(i).setZero();
      a(i, i) = 1.0;
    }
  }
  const Eigen::MatrixXd cov = s2 * a.inverse();
  std::array<double, kCount> sigma{};
  for (int i = 0; i < kCount; ++i) {
    sigma[static_cast<std::size_t>(i)] = free[static_cast<std::size_t>(i)]
                                             ? std::sqrt(std::max(cov(i, i), 0.0))
                                             : std::numeric_limits<double>::infinity();
  }
  return sigma;
}

/// Validation: each held-out piece's start state fitted to its lead only, the rest predicted;
/// the prediction goes into `simulated`; the rms of the predicted rows.
double validate(Fit& fit, const Theta& t, std::vector<Piece> held_out,
                std::vector<double>& simulated) {
  fit.run_servo(t);
  double sum = 0.0;
  std::size_t count = 0;
  std::vector<double> y;
  for (auto& p : held_out) {
    fit.fit_start(t, p);
    y.resize(p.end - p.begin);
    fit.simulate(t, p, p.x0_m, p.v0_m_s, y.data());
    for (std::size_t k = 0; k < y.size(); ++k) {
      simulated[p.begin + k] = y[k];
      if (k >= p.lead) {
        const double e = y[k] - fit.measured(p.begin + k);
        sum += e * e;
        ++count;
      }
    }
  }
  return count > 0 ? std::sqrt(sum / static_cast<double>(count)) : 0.0;
}

}  // namespace

IdentificationResult identify(const IdentRecord& record, const BallBeamParams& initial,
                              const IdentifyOptions& options) {
  if (record.position_m.size() != record.command_rad.size()) {
    throw std::invalid_argument("the record has " + std::to_string(record.position_m.size()) +
                                " readings but " + std::to_string(record.command_rad.size()) +
                                " commands");
  }
  if (!(record.period_s > 0.0)) {
    throw std::invalid_argument("the record's period must be positive");
  }
  const auto rows_per =
      static_cast<std::size_t>(std::max(std::lround(options.segment_s / record.period_s), 10L));
  const std::size_t rows = record.position_m.size();
  const auto split = static_cast<std::size_t>(
      std::llround(static_cast<double>(rows) * (1.0 - options.validation_fraction)));
  if (split < 8 * rows_per || rows - split < rows_per) {
    throw std::invalid_argument("the record's " + std::to_string(rows) +
                                " periods are too few: the fit needs 8 pieces of " +
                                std::to_string(rows_per) + " and the validation one");
  }
  for (std::size_t k = 0; k < rows; ++k) {
    if (!std::isfinite(record.position_m[k]) || !std::isfinite(record.command_rad[k])) {
      throw std::invalid_argument("row " + std::to_string(k) + " of the record is not a number");
    }
  }

  Fit fit(record, initial, options);
  const std::vector<Piece> first_pieces = pieces_over(record, 0, split, rows_per, rows_per);
  Theta first = theta_of(initial, options.initial_offset_rad, options.initial_delay_s);
  first[kGain] = options.initial_gain;
  first = feasible(first);
  IdentificationResult result;
  {
    std::vector<Piece> p = first_pieces;
    Eigen::VectorXd r0;
    fit.residuals(first, p, true, r0);
    result.initial_rms_m = rms(r0);
  }
  Descent best = best_descent(fit, first, first_pieces, options.max_iterations);
  bool delay_found = false;
  best = with_delay_tested(fit, std::move(best), first, record.period_s, options.max_iterations,
                           result.delay_statistic, delay_found);
  result.iterations = best.iterations;
  Theta t = best.t;
  std::vector<Piece> pieces = std::move(best.pieces);
  Eigen::VectorXd r = std::move(best.r);
  std::array<bool, kCount> free{};
  fit.run_servo(t);  // best.r is the residual at t already; the servo's run says if it bound
  const bool rate_bound = fit.rate_bound();

  // Uncertainties: the Jacobian at the optimum with each piece's start state projected out.
  // At the coarse step: a parameter moves the residuals if a change of a few per cent does.
  const Eigen::MatrixXd jp =
      projected_jacobian(fit, t, pieces, r, kDeltas.front(), delay_found, free);
  const double dof =
      residual_dof(fit, static_cast<std::size_t>(r.size()), pieces.size(), delay_found);
  const double s2 = r.squaredNorm() / std::max(dof, 1.0);
  const std::array<double, kCount> sigma = sigmas(jp, free, s2);

  result.plant = params_of(initial, t);
  result.level_offset_rad = t[kOffset];
  result.command_gain = t[kGain];
  result.delay_s = t[kDelay];
  result.noise_m = std::sqrt(s2);
  result.fit_rms_m = rms(r);
  result.validation_start = split;
  result.simulated_m.assign(rows, std::numeric_limits<double>::quiet_NaN());
  {
    std::size_t at = 0;
    for (const auto& p : pieces) {
      for (std::size_t k = p.begin; k < p.end; ++k, ++at) {
        result.simulated_m[k] = record.position_m[k] + r[static_cast<Eigen::Index>(at)];
      }
    }
  }
  const auto lead = static_cast<std::size_t>(
      std::max(std::lround(options.validation_lead_s / record.period_s), 3L));
  result.validation_rms_m =
      validate(fit, t, pieces_over(record, split, rows, rows_per, lead), result.simulated_m);

  const Theta start = theta_of(initial, options.initial_offset_rad, options.initial_delay_s);
  auto add = [&](Index i, std::string key, std::string unit, double per_si) {
    const auto u = static_cast<std::size_t>(i);
    result.parameters.push_back(
        IdentifiedParameter{std::move(key), std::move(unit), t[i] * per_si, sigma[u] * per_si,
                            free[u] && (i != kRate || rate_bound), start[i] * per_si});
  };
  add(kOffset, "level_offset_deg", "deg", kDegPerRad);
  add(kLag, "plant.servo_time_constant_s", "s", 1.0);
  add(kRate, "plant.servo_rate_limit_deg_s", "deg/s", kDegPerRad);
  add(kViscous, "plant.viscous_friction_per_s", "1/s", 1.0);
  add(kCoulomb, "plant.coulomb_friction_cm_s2", "cm/s^2", kCmPerM);
  {
    // Breakaway is fitted as its excess over Coulomb; reported as the configured key.
    const double value = result.plant.breakaway_friction_m_s2 * kCmPerM;
    const double s = std::hypot(sigma[kCoulomb], sigma[kBreakawayExtra]) * kCmPerM;
    result.parameters.push_back(IdentifiedParameter{"plant.breakaway_friction_cm_s2", "cm/s^2",
                                                    value, s, free[kBreakawayExtra],
                                                    initial.breakaway_friction_m_s2 * kCmPerM});
  }
  result.parameters.push_back(IdentifiedParameter{
      "sensor.noise_cm", "cm", result.noise_m * kCmPerM,
      result.noise_m * kCmPerM / std::sqrt(2.0 * std::max(dof, 1.0)), true, 0.0});
  add(kDelay, "sensor.delay_s", "s", 1.0);
  if (options.fit_gain) {
    add(kGain, "command_gain", "", 1.0);
  }
  // A rate limit the record never reached is not identified: the initial value stays.
  if (!rate_bound) {
    result.plant.servo_rate_limit_rad_s = initial.servo_rate_limit_rad_s;
    result.parameters[kRate].value = initial.servo_rate_limit_rad_s * kDegPerRad;
  }
  return result;
}

}  // namespace qbeam
