// coning: classical coning of the IMU about its own origin (held at origin_n), q = q0 ⊗ coning(α, Ωt); see
// coning.hpp for the closed forms. Pure rotation at the IMU point, so the accelerometers see gravity only,
// while the tip (at tip_offset_b) moves on a small circle.
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/sim/coning.hpp"
#include "tiptrack/sim/jet_trajectory.hpp"
#include "tiptrack/sim/trajectory_builders.hpp"

namespace tiptrack::sim {
namespace {

class ConingTrajectory final : public JetTrajectory<ConingTrajectory> {
 public:
  explicit ConingTrajectory(const TrajectoryOptions& o)
      : imu_origin_(o.origin_n),
        tip_offset_b_(o.tip_offset_b),
        q0_(quat_from_euler(o.initial_euler_rad.x(), o.initial_euler_rad.y(), o.initial_euler_rad.z())),
        half_angle_(o.coning_half_angle_rad),
        angular_frequency_(2.0 * M_PI * o.coning_frequency_hz) {}

  template <class S>
  JetPose<S> tip_pose(const S& t) const {
    const JetQuat<S> q = promote<S>(q0_) * coning_quaternion(half_angle_, S(angular_frequency_ * t));
    return {tip_from_imu_position(promote<S>(imu_origin_), q, tip_offset_b_), q};
  }
  std::string name() const override { return "coning"; }

 private:
  Vec3 imu_origin_;
  Vec3 tip_offset_b_;
  Quat q0_;
  double half_angle_;
  double angular_frequency_;
};

}  // namespace

std::unique_ptr<Trajectory> detail::make_coning(const TrajectoryOptions& o) {
  require_positive(o.coning_frequency_hz, "coning_frequency_hz");
  require_non_negative(o.coning_half_angle_rad, "coning_half_angle_rad");
  return std::make_unique<ConingTrajectory>(o);
}

}  // namespace tiptrack::sim
