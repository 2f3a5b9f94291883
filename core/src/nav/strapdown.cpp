#include "tiptrack/nav/strapdown.hpp"

#include "tiptrack/common/rotation.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace tiptrack::nav {

namespace {

/// Coning coefficients k_i for n previous intervals, row n − 1 (strapdown.hpp): exact for ω quadratic in
/// time (Σ i k_i = 1/12, Σ i² k_i = 0) and matched to pure coning up to λ^{2n−3}.
constexpr double kConingCoefficients[kMaxPreviousIntervals][kMaxPreviousIntervals] = {
    {1.0 / 12.0, 0.0, 0.0, 0.0, 0.0},
    {1.0 / 6.0, -1.0 / 24.0, 0.0, 0.0, 0.0},
    {29.0 / 120.0, -7.0 / 60.0, 1.0 / 40.0, 0.0, 0.0},
    {239.0 / 840.0, -19.0 / 105.0, 19.0 / 280.0, -3.0 / 280.0, 0.0},
    {787.0 / 2520.0, -293.0 / 1260.0, 97.0 / 840.0, -41.0 / 1260.0, 1.0 / 252.0},
};

/// Sculling coefficients for n previous intervals, row n − 1: pure coning/sculling matched up to λ^{2n−1}.
constexpr double kScullingCoefficients[kMaxPreviousIntervals][kMaxPreviousIntervals] = {
    {1.0 / 12.0, 0.0, 0.0, 0.0, 0.0},
    {7.0 / 60.0, -1.0 / 60.0, 0.0, 0.0, 0.0},
    {113.0 / 840.0, -13.0 / 420.0, 1.0 / 280.0, 0.0, 0.0},
    {367.0 / 2520.0, -53.0 / 1260.0, 1.0 / 120.0, -1.0 / 1260.0, 0.0},
    {4247.0 / 27720.0, -703.0 / 13860.0, 61.0 / 4620.0, -31.0 / 13860.0, 1.0 / 5544.0},
};

/// Σ i² k_i over a coefficient row.
double second_moment(const double* k, int intervals) {
  double sum = 0.0;
  for (int i = 1; i <= intervals; ++i) sum += static_cast<double>(i * i) * k[i - 1];
  return sum;
}

/// ΔR_sf / h from quadratic fits of ω h and f h through three increments (strapdown.hpp, "Position").
Vec3 quadratic_position_increment(const Vec3& theta_k, const Vec3& vel_k, const Vec3& theta_k1,
                                  const Vec3& vel_k1, const Vec3& theta_k2, const Vec3& vel_k2) {
  // Coefficients of s^0..s^2 (s = τ/h over the newest interval): c1 = I_k − I_{k−1},
  // c2 = (I_k − 2 I_{k−1} + I_{k−2})/2, c0 = I_k − c1/2 − c2/3.
  const Vec3 w1 = theta_k - theta_k1, w2 = 0.5 * (theta_k - 2.0 * theta_k1 + theta_k2);
  const Vec3 w0 = theta_k - 0.5 * w1 - w2 / 3.0;
  const Vec3 f1 = vel_k - vel_k1, f2 = 0.5 * (vel_k - 2.0 * vel_k1 + vel_k2);
  const Vec3 f0 = vel_k - 0.5 * f1 - f2 / 3.0;
  const Vec3 f[3] = {f0, f1, f2};
  const Vec3 a[4] = {Vec3::Zero(), w0, 0.5 * w1, w2 / 3.0};  // α = Σ a_i s^i
  auto weight = [](int n) { return 1.0 / ((n + 1) * (n + 2)); };  // ∫₀¹ (1 − s) s^n ds
  Vec3 out = weight(0) * f0 + weight(1) * f1 + weight(2) * f2;
  // ⅙[α×]³ f, leading term only: α ≈ Δθ s, f ≈ Δv → (1/6)·(1/20) Δθ×(Δθ×(Δθ×Δv)).
  out += (1.0 / 120.0) * theta_k.cross(theta_k.cross(theta_k.cross(vel_k)));
  // Terms up to fifth order in h (a_i ~ h^i, f_j ~ h^{j+1}).
  for (int i = 1; i <= 3; ++i) {
    for (int j = 0; j < 3 && i + j <= 4; ++j) out += weight(i + j) * a[i].cross(f[j]);
  }
  for (int i = 1; i <= 3; ++i) {
    for (int j = 1; j <= 3 && i + j <= 4; ++j) {
      for (int l = 0; l < 3 && i + j + l <= 4; ++l) out += 0.5 * weight(i + j + l) * a[i].cross(a[j].cross(f[l]));
    }
  }
  return out;
}

}  // namespace

Strapdown::Strapdown(const NavState& initial, const StrapdownOptions& options) : options_(options) {
  if (options_.samples < 2 || options_.samples > kMaxPreviousIntervals + 1) {
    throw std::invalid_argument("StrapdownOptions::samples must be between 2 and " +
                                std::to_string(kMaxPreviousIntervals + 1));
  }
  if (options_.earth_rate) {
    // ω_ie in NED at latitude L: Ω [cos L, 0, −sin L].
    earth_rate_n_ = kEarthRate * Vec3(std::cos(options_.latitude_rad), 0.0, -std::sin(options_.latitude_rad));
  }
  reset(initial);
}

void Strapdown::reset(const NavState& state) {
  state_ = state;
  state_.q_nb.normalize();
  for (int i = 0; i < kMaxPreviousIntervals; ++i) {
    history_theta_[i].setZero();
    history_velocity_[i].setZero();
  }
  history_count_ = 0;
  previous_dt_ = 0.0;
  step_ = StrapdownStep{};
  step_.c_previous = step_.c_current = state_.q_nb.toRotationMatrix();
  prefilter_.reset();
}

void Strapdown::push_history(const Vec3& delta_theta, const Vec3& delta_velocity) {
  for (int i = kMaxPreviousIntervals - 1; i > 0; --i) {
    history_theta_[i] = history_theta_[i - 1];
    history_velocity_[i] = history_velocity_[i - 1];
  }
  history_theta_[0] = delta_theta;
  history_velocity_[0] = delta_velocity;
  if (history_count_ < kMaxPreviousIntervals) ++history_count_;
}

void Strapdown::conditioned(const ImuIncrement& increment, const Mat3& c_previous, Vec3& delta_theta,
                            Vec3& delta_velocity) {
  delta_theta = increment.delta_theta;
  delta_velocity = increment.delta_velocity;
  if (options_.prefilter.enabled) {
    if (!prefilter_) {
      prefilter_.emplace(1.0 / increment.dt, options_.prefilter.highpass_hz, options_.prefilter.lowpass_hz);
    }
    const ImuIncrement filtered = prefilter_->apply(increment);
    delta_theta = filtered.delta_theta;
    delta_velocity = filtered.delta_velocity;
  }
  if (options_.earth_rate) {
    // Δθ_nb = Δθ_ib − C_{k−1}ᵀ ω_ie^n h (the frame's own rotation is seen by the gyros; thesis §2.2.7).
    delta_theta -= c_previous.transpose() * earth_rate_n_ * increment.dt;
  }
}

void Strapdown::prime(const ImuIncrement& previous) {
  if (!(previous.dt > 0.0)) throw std::invalid_argument("Strapdown::prime: increment dt must be positive");
  Vec3 dtheta = previous.delta_theta;
  if (options_.earth_rate) dtheta -= state_.q_nb.toRotationMatrix().transpose() * earth_rate_n_ * previous.dt;
  push_history(dtheta, previous.delta_velocity);
  previous_dt_ = previous.dt;
}

const NavState& Strapdown::update(const ImuIncrement& increment) {
  const double h = increment.dt;
  if (!(h > 0.0)) throw std::invalid_argument("Strapdown::update: increment dt must be positive");

  const Mat3 c_previous = step_.c_current;
  Vec3 dtheta, dvel;
  conditioned(increment, c_previous, dtheta, dvel);

  // Without history (first update, not primed) the rates are taken as constant: previous = current. That
  // zeroes the coning and sculling terms (as zero history would) and keeps the position split unbiased.
  const bool has_history = history_count_ > 0;
  const Vec3 dtheta_prev = has_history ? history_theta_[0] : dtheta;
  const Vec3 dvel_prev = has_history ? history_velocity_[0] : dvel;
  const int intervals = std::min(options_.samples - 1, std::max(history_count_, 1));
  const double* k = kConingCoefficients[intervals - 1];

  // Attitude: thesis eq. 2.46–2.48, coning-corrected rotation vector, q_k = q_{k−1} ⊗ exp(φ_k).
  Vec3 phi = dtheta;
  if (options_.coning_compensation) {
    phi += k[0] * dtheta_prev.cross(dtheta);
    for (int i = 1; i < intervals; ++i) phi += k[i] * history_theta_[i].cross(dtheta);
  }
  Quat q = state_.q_nb * quat_from_rotvec(phi);
  q.normalize();

  // Velocity: rotation + sculling compensated specific-force increment in the b(k−1) frame.
  Vec3 dv_sf = dvel;
  if (options_.rotation_compensation) {
    // ∫(I + [α×] + ½[α×]² + ⅙[α×]³) f dτ with α ≈ Δθ τ/h. For a constant rate Θ = [Δθ×] the exact
    // correction is the Bernoulli series Δv_sf = (I + Θ/2 + Θ²/12 + 0·Θ³ − Θ⁴/720 …) Δv; the sculling sum
    // contributes −(Σ i s_i) Θ² − ½(Σ i² s_i) Θ³ − … there, so the explicit terms are ½, 1/12 + 1/12 = 1/6
    // and ½ Σ i² s_i (1/24 for the two-sample set), which makes the update exact to Θ³ for any rotation
    // about a fixed axis (a spinning tool in gravity, a turntable).
    const Vec3 once = dtheta.cross(dvel), twice = dtheta.cross(once);
    dv_sf += 0.5 * once + (1.0 / 6.0) * twice;
    if (options_.sculling_compensation) {
      dv_sf += 0.5 * second_moment(kScullingCoefficients[intervals - 1], intervals) * dtheta.cross(twice);
    }
  }
  if (options_.sculling_compensation) {
    const double* ks = kScullingCoefficients[intervals - 1];
    dv_sf += ks[0] * (dtheta_prev.cross(dvel) + dvel_prev.cross(dtheta));
    for (int i = 1; i < intervals; ++i) {
      dv_sf += ks[i] * (history_theta_[i].cross(dvel) + history_velocity_[i].cross(dtheta));
    }
  }
  Vec3 accel_n_nonspecific = options_.prefilter.enabled ? Vec3::Zero() : options_.gravity_n;
  if (options_.earth_rate) accel_n_nonspecific -= 2.0 * earth_rate_n_.cross(state_.velocity);
  const Vec3 velocity_previous = state_.velocity;
  const Vec3 velocity = velocity_previous + c_previous * dv_sf + accel_n_nonspecific * h;

  // Position.
  Vec3 delta_position;
  if (options_.position_integration == PositionIntegration::kTrapezoid) {
    delta_position = 0.5 * (velocity_previous + velocity) * h;
  } else if (!options_.sculling_compensation || !options_.rotation_compensation) {
    // Uncompensated comparisons: f (and ω) constant over the interval, rotation term as switched.
    Vec3 dr_sf = 0.5 * dvel;
    if (options_.rotation_compensation) {
      dr_sf += (1.0 / 6.0) * dtheta.cross(dvel) + (1.0 / 24.0) * dtheta.cross(dtheta.cross(dvel)) +
               (1.0 / 120.0) * dtheta.cross(dtheta.cross(dtheta.cross(dvel)));
    }
    delta_position = velocity_previous * h + c_previous * (dr_sf * h) + 0.5 * accel_n_nonspecific * h * h;
  } else if (history_count_ >= 2) {
    delta_position = velocity_previous * h +
                     c_previous * (quadratic_position_increment(dtheta, dvel, history_theta_[0],
                                                                history_velocity_[0], history_theta_[1],
                                                                history_velocity_[1]) * h) +
                     0.5 * accel_n_nonspecific * h * h;
  } else {
    // ΔR_sf / h = V/2 + D/6 + A×V/6 + A×D/12 + B×V/24 + B×D/40 + Δθ×(Δθ×Δv)/24 (derivation in the header).
    const Vec3 mean_theta = 0.5 * (dtheta + dtheta_prev);  // A
    const Vec3 diff_theta = dtheta - dtheta_prev;          // B
    const Vec3 mean_vel = 0.5 * (dvel + dvel_prev);        // V
    const Vec3 diff_vel = dvel - dvel_prev;                // D
    Vec3 dr_sf = 0.5 * mean_vel + (1.0 / 6.0) * diff_vel;
    dr_sf += (1.0 / 24.0) * dtheta.cross(dtheta.cross(dvel)) +
             (1.0 / 120.0) * dtheta.cross(dtheta.cross(dtheta.cross(dvel))) + (1.0 / 6.0) * mean_theta.cross(mean_vel) +
             (1.0 / 12.0) * mean_theta.cross(diff_vel) + (1.0 / 24.0) * diff_theta.cross(mean_vel) +
             (1.0 / 40.0) * diff_theta.cross(diff_vel);
    delta_position = velocity_previous * h + c_previous * (dr_sf * h) + 0.5 * accel_n_nonspecific * h * h;
  }

  state_.t_ns = increment.t_ns;
  state_.q_nb = q;
  state_.velocity = velocity;
  state_.position += delta_position;

  step_.dt = h;
  step_.previous_dt = previous_dt_;
  step_.delta_theta = dtheta;
  step_.previous_delta_theta = dtheta_prev;
  step_.delta_velocity = dvel;
  step_.previous_delta_velocity = dvel_prev;
  step_.c_previous = c_previous;
  step_.c_current = q.toRotationMatrix();

  push_history(dtheta, dvel);
  previous_dt_ = h;
  return state_;
}

}  // namespace tiptrack::nav
