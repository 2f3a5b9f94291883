#include "tiptrack/sim/imu_synthesizer.hpp"

#include "tiptrack/sim/rigid_body.hpp"

#include <array>
#include <cmath>
#include <stdexcept>

namespace tiptrack::sim {
namespace {

// 5-point Gauss–Legendre nodes and weights on [−1, 1].
constexpr std::array<double, 5> kNodes = {-0.9061798459386640, -0.5384693101056831, 0.0, 0.5384693101056831,
                                          0.9061798459386640};
constexpr std::array<double, 5> kWeights = {0.2369268850561891, 0.4786286704993665, 0.5688888888888889,
                                            0.4786286704993665, 0.2369268850561891};

/// splitmix64: a counter-based hash, so that the jitter of sample k is drawn directly from (seed, k) without
/// replaying a generator over the k − 1 earlier samples (random access for chunked generation).
std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// A standard normal variate for (seed, k), Box–Muller on two 53-bit uniforms from the hash.
double standard_normal(std::uint64_t seed, std::int64_t k) {
  const std::uint64_t h1 = splitmix64(seed ^ splitmix64(static_cast<std::uint64_t>(k)));
  const std::uint64_t h2 = splitmix64(h1);
  const double u1 = (static_cast<double>(h1 >> 11) + 0.5) * 0x1.0p-53;  // (0, 1)
  const double u2 = static_cast<double>(h2 >> 11) * 0x1.0p-53;          // [0, 1)
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

}  // namespace

ImuSynthesizer::ImuSynthesizer(std::shared_ptr<const Trajectory> trajectory, const SynthesisConfig& config)
    : trajectory_(std::move(trajectory)), config_(config) {
  if (!trajectory_) throw std::invalid_argument("ImuSynthesizer needs a trajectory");
  if (!(config_.rate_hz > 0.0)) throw std::invalid_argument("IMU rate_hz must be positive");
  if (!(config_.jitter_sigma_s >= 0.0)) throw std::invalid_argument("jitter_sigma_s must not be negative");
  if (config_.quadrature_subintervals < 1) throw std::invalid_argument("quadrature_subintervals must be >= 1");
  earth_rate_n_ = config_.earth_rate ? Vec3(kEarthRate * std::cos(config_.latitude_rad), 0.0,
                                            -kEarthRate * std::sin(config_.latitude_rad))
                                     : Vec3::Zero();
}

std::int64_t ImuSynthesizer::sample_time_ns(std::int64_t k) const {
  return static_cast<std::int64_t>(std::llround(static_cast<long double>(k) * 1e9L / config_.rate_hz));
}

double ImuSynthesizer::sample_time(std::int64_t k) const { return static_cast<double>(k) / config_.rate_hz; }

double ImuSynthesizer::sampling_instant(std::int64_t k) const { return sample_time(k) + jitter_offset(k); }

double ImuSynthesizer::jitter_offset(std::int64_t k) const {
  if (config_.jitter_sigma_s == 0.0) return 0.0;
  return config_.jitter_sigma_s * standard_normal(config_.seed, k);
}

KinematicState ImuSynthesizer::tip_truth(double t) const { return trajectory_->tip_state(t); }

KinematicState ImuSynthesizer::imu_truth(double t) const {
  return imu_point_state(trajectory_->tip_state(t), config_.tip_offset_b);
}

Vec3 ImuSynthesizer::angular_rate_ib_b(const KinematicState& imu) const {
  if (!config_.earth_rate) return imu.omega_b;
  return imu.omega_b + imu.q_nb.conjugate() * earth_rate_n_;
}

Vec3 ImuSynthesizer::specific_force_b(const KinematicState& imu) const {
  Vec3 inertial_minus_gravity = imu.acceleration - config_.gravity_n;
  if (config_.earth_rate) {
    inertial_minus_gravity += 2.0 * earth_rate_n_.cross(imu.velocity) +
                              earth_rate_n_.cross(earth_rate_n_.cross(imu.position));
  }
  return imu.q_nb.conjugate() * inertial_minus_gravity;  // f^b = C_n^b (…)
}

ImuIncrement ImuSynthesizer::increment(std::int64_t k) const {
  // The interval length is formed from the integer clock and the jitter offsets, not as a difference of two
  // large double times (which would lose ~1e-12 s at t = 3 h).
  const std::int64_t start_ns = sample_time_ns(k - 1), end_ns = sample_time_ns(k);
  const double start_jitter = jitter_offset(k - 1);
  const double end_jitter = jitter_offset(k);
  const double start = sample_time(k - 1) + start_jitter;
  const double length = ns_to_seconds(end_ns - start_ns) + (end_jitter - start_jitter);
  const int pieces = config_.quadrature_subintervals;
  const double piece_length = length / pieces;
  Vec3 delta_theta = Vec3::Zero();
  Vec3 delta_velocity = Vec3::Zero();
  for (int p = 0; p < pieces; ++p) {
    const double mid = start + (p + 0.5) * piece_length;
    const double half = 0.5 * piece_length;
    for (std::size_t i = 0; i < kNodes.size(); ++i) {
      const KinematicState imu = imu_truth(mid + half * kNodes[i]);
      delta_theta += (kWeights[i] * half) * angular_rate_ib_b(imu);
      delta_velocity += (kWeights[i] * half) * specific_force_b(imu);
    }
  }
  ImuIncrement out;
  out.t_ns = end_ns;
  out.dt = ns_to_seconds(end_ns - start_ns);
  out.delta_theta = delta_theta;
  out.delta_velocity = delta_velocity;
  return out;
}

}  // namespace tiptrack::sim
