// hand-3d: free 3-D hand motion. Each tip coordinate and each Euler angle (roll, pitch, yaw about the base
// attitude) is a seeded sum of hand_components sinusoids, 0.1–2 Hz, amplitudes ∝ 1/f and bounded by
// hand_position_amplitude_m (±10 cm) and hand_attitude_amplitude_rad (±30°); physiological tremor on top.
// With the default base attitude the pitch stays within ±30.1°, far from the Euler singularity (which only
// affects the inverse map anyway: the attitude is generated forward as Rz ⊗ Ry ⊗ Rx).
#include "tiptrack/sim/jet_trajectory.hpp"
#include "tiptrack/sim/sinusoid_sum.hpp"
#include "tiptrack/sim/trajectory_builders.hpp"
#include "tiptrack/sim/tremor.hpp"

namespace tiptrack::sim {
namespace {

class HandMotionTrajectory final : public JetTrajectory<HandMotionTrajectory> {
 public:
  explicit HandMotionTrajectory(const TrajectoryOptions& o) : origin_(o.origin_n), base_euler_(o.initial_euler_rad) {
    std::mt19937_64 rng(o.seed);
    position_ = SinusoidSum3::random(rng, o.hand_components, o.hand_min_frequency_hz, o.hand_max_frequency_hz,
                                     o.hand_position_amplitude_m, SinusoidSum::Weighting::kInverseFrequency);
    attitude_ = SinusoidSum3::random(rng, o.hand_components, o.hand_min_frequency_hz, o.hand_max_frequency_hz,
                                     o.hand_attitude_amplitude_rad, SinusoidSum::Weighting::kInverseFrequency);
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
