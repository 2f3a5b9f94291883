// hand-3d: free 3-D hand motion. Each tip coordinate and each Euler angle (roll, pitch, yaw about the base
// attitude) is a seeded sum of hand_components sinusoids, 0.1–2 Hz, amplitudes ∝ 1/f and bounded by
// hand_position_amplitude_m (±10 cm) and hand_attitude_amplitude_rad (±30°); physiological tremor on top.
//
// Rate bound. With amplitudes ∝ 1/f every component of an angle contributes the same peak rate,
// 2π·A/Σ(1/f_i), so a draw whose frequencies all fall near 2 Hz turns ±30° at up to 2π·30°·2 Hz = 377 °/s per
// angle; the default draws reached 345 °/s of body rate, beyond the ±300 °/s of the thesis' 3DM-GX1 (the
// sensor chosen for this hand-held use), i.e. a tool swung like a whip rather than guided to a target. The
// thesis' own hand motions are slow tracing (§5, voluntary motion below 2 Hz, tremor 2.5–17 Hz, §2.2.8).
// We therefore bound each Euler angle's peak rate Σ A_i ω_i by kMaxEulerRate = 120 °/s, scaling that angle's
// voluntary amplitudes down when a draw exceeds it (most draws are unchanged: their slow components carry
// the excursion). The body rate is E(φ, θ)·[φ̇, θ̇, ψ̇]; at the peaks of three independent sums and |θ| ≤ 30°
// it stays below the range (max |ω| over seeds 1–40 × 60 s checked in test_sim_trial.cpp).
// With the default base attitude the pitch stays within ±30.1°, far from the Euler singularity (which only
// affects the inverse map anyway: the attitude is generated forward as Rz ⊗ Ry ⊗ Rx).
#include "tiptrack/sim/jet_trajectory.hpp"
#include "tiptrack/sim/sinusoid_sum.hpp"
#include "tiptrack/sim/trajectory_builders.hpp"
#include "tiptrack/sim/tremor.hpp"

#include <cmath>
#include <vector>

namespace tiptrack::sim {
namespace {

constexpr double kMaxEulerRate = 120.0 * M_PI / 180.0;  // rad/s, per Euler angle (see top)

/// The sum with its amplitudes scaled so that its peak rate Σ A_i ω_i is at most max_rate.
SinusoidSum with_rate_bound(const SinusoidSum& sum, double max_rate) {
  double peak_rate = 0.0;
  for (const SinusoidComponent& c : sum.components()) peak_rate += std::abs(c.amplitude) * c.angular_frequency;
  if (peak_rate <= max_rate) return sum;
  std::vector<SinusoidComponent> scaled = sum.components();
  for (SinusoidComponent& c : scaled) c.amplitude *= max_rate / peak_rate;
  return SinusoidSum(std::move(scaled));
}

class HandMotionTrajectory final : public JetTrajectory<HandMotionTrajectory> {
 public:
  explicit HandMotionTrajectory(const TrajectoryOptions& o) : origin_(o.origin_n), base_euler_(o.initial_euler_rad) {
    std::mt19937_64 rng(o.seed);
    position_ = SinusoidSum3::random(rng, o.hand_components, o.hand_min_frequency_hz, o.hand_max_frequency_hz,
                                     o.hand_position_amplitude_m, SinusoidSum::Weighting::kInverseFrequency);
    attitude_ = SinusoidSum3::random(rng, o.hand_components, o.hand_min_frequency_hz, o.hand_max_frequency_hz,
                                     o.hand_attitude_amplitude_rad, SinusoidSum::Weighting::kInverseFrequency);
    for (SinusoidSum& angle : attitude_.axis) angle = with_rate_bound(angle, kMaxEulerRate);
    tremor_ = Tremor(rng, o);
  }

  template <class S>
  JetPose<S> tip_pose(const S& t) const {
    const JetVec3<S> tremor_offset = tremor_.position_offset(t);
    const JetVec3<S> position{origin_.x() + position_.axis[0](t) + tremor_offset[0],
                              origin_.y() + position_.axis[1](t) + tremor_offset[1],
                              origin_.z() + position_.axis[2](t) + tremor_offset[2]};
    const JetQuat<S> hand = euler_zyx(base_euler_.x() + attitude_.axis[0](t), base_euler_.y() + attitude_.axis[1](t),
                                      base_euler_.z() + attitude_.axis[2](t));
    return {position, hand * tremor_.attitude_offset(t)};
  }
  std::string name() const override { return "hand-3d"; }

 private:
  Vec3 origin_;
  Vec3 base_euler_;
  SinusoidSum3 position_;
  SinusoidSum3 attitude_;
  Tremor tremor_;
};

}  // namespace

std::unique_ptr<Trajectory> detail::make_hand_3d(const TrajectoryOptions& o) {
  require_positive(o.hand_min_frequency_hz, "hand_min_frequency_hz");
  if (!(o.hand_max_frequency_hz >= o.hand_min_frequency_hz)) {
    throw std::invalid_argument("hand_max_frequency_hz must be >= hand_min_frequency_hz");
  }
  if (o.hand_components < 1) throw std::invalid_argument("hand_components must be at least 1");
  require_non_negative(o.hand_position_amplitude_m, "hand_position_amplitude_m");
  require_non_negative(o.hand_attitude_amplitude_rad, "hand_attitude_amplitude_rad");
  if (std::abs(o.initial_euler_rad.y()) + o.hand_attitude_amplitude_rad + o.tremor_attitude_amplitude_rad >= 0.5 * M_PI) {
    throw std::invalid_argument("hand-3d pitch excursion must stay below 90 degrees");
  }
  require_non_negative(o.tremor_position_amplitude_m, "tremor_position_amplitude_m");
  require_non_negative(o.tremor_attitude_amplitude_rad, "tremor_attitude_amplitude_rad");
  require_positive(o.tremor_min_frequency_hz, "tremor_min_frequency_hz");
  return std::make_unique<HandMotionTrajectory>(o);
}

}  // namespace tiptrack::sim
