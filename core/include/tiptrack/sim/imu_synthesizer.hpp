#pragma once
// Exact IMU synthesis: the error-free Δθ and Δv a strapdown IMU at the tool's IMU point would report for a
// trajectory. The error model (tiptrack::imu::ImuErrorModel) is applied on top by the caller.
//
// Sample k ends at the nominal instant t_k = k / rate (int64 ns clock, ImuIncrement::t_ns) and covers the
// interval (τ_{k−1}, τ_k] between the TRUE sampling instants τ_k = t_k + ε_k, ε_k ~ N(0, jitter_sigma_s²)
// (deterministic per k and seed; zero without jitter). The reported t_ns and dt stay nominal, as a real IMU's
// time stamps do.
//   Δθ_k = ∫ ω_ib^b dt,  ω_ib^b = ω_nb^b + C_n^b ω_ie^n                     (ω_ie^n only with earth_rate)
//   Δv_k = ∫ f^b dt,     f^b   = C_n^b (a_A − g_n + 2 ω_ie^n × v_A + ω_ie^n × (ω_ie^n × p_A))
// with a_A, v_A, p_A the IMU point's kinematics relative to the (earth-fixed, local-level NED) nav frame and
// g_n the plumb-bob gravity (which already holds the centripetal term at the nav origin; the last term is its
// variation over the workspace). ω_ie^n = Ω_e [cos L, 0, −sin L] at latitude L.
// The integrals use Gauss–Legendre quadrature, 2 sub-intervals × 5 nodes (exact for polynomials of degree 9
// on each half interval): for the motions here (≤ 20 Hz content sampled at ≥ 100 Hz) the relative error is
// below 1e-14, see test_synthesis.cpp.
#include "tiptrack/common/types.hpp"
#include "tiptrack/sim/trajectory.hpp"

#include <memory>

namespace tiptrack::sim {

struct SynthesisConfig {
  double rate_hz = 100.0;
  Vec3 tip_offset_b = Vec3(0.0, 0.0, 0.15);  ///< tip relative to the IMU origin, body axes (lever arm r_P/A)
  Vec3 gravity_n = Vec3(0.0, 0.0, kStandardGravity);
  bool earth_rate = false;    ///< thesis §2.2.7: off by default, for turntable work
  double latitude_rad = 0.0;  ///< used with earth_rate
  double jitter_sigma_s = 0.0;  ///< standard deviation of the true sampling instant about the nominal one
  std::uint64_t seed = 1;     ///< seed of the jitter
  int quadrature_subintervals = 2;  ///< Gauss–Legendre sub-intervals per sample (5 nodes each)
};

class ImuSynthesizer {
 public:
  /// Throws std::invalid_argument for a null trajectory, rate <= 0, negative jitter or subintervals < 1.
  ImuSynthesizer(std::shared_ptr<const Trajectory> trajectory, const SynthesisConfig& config);

  /// The exact increment of sample k: interval (τ_{k−1}, τ_k], reported at t_k with dt = t_k − t_{k−1}.
  ImuIncrement increment(std::int64_t k) const;

  /// Nominal time stamp of sample k, ns (k / rate rounded to the nanosecond).
  std::int64_t sample_time_ns(std::int64_t k) const;
  /// Nominal time of sample k, s (k / rate).
  double sample_time(std::int64_t k) const;
  /// True sampling instant τ_k = t_k + ε_k, s.
  double sampling_instant(std::int64_t k) const;
  /// ε_k = τ_k − t_k, s (0 without jitter).
  double jitter_offset(std::int64_t k) const;

  /// Exact kinematics of the IMU origin / of the tool tip at time t.
  KinematicState imu_truth(double t) const;
  KinematicState tip_truth(double t) const;

  /// The integrands at time t: ω_ib^b and f^b of the ideal IMU.
  Vec3 angular_rate_ib_b(const KinematicState& imu) const;
  Vec3 specific_force_b(const KinematicState& imu) const;

  const SynthesisConfig& config() const { return config_; }
  const Trajectory& trajectory() const { return *trajectory_; }

 private:
  std::shared_ptr<const Trajectory> trajectory_;
  SynthesisConfig config_;
  Vec3 earth_rate_n_;
};

}  // namespace tiptrack::sim
