// Pivoting about a fixed tip (thesis §2.2.2, Figs. 3–6): the tip stays at origin_n exactly while the tool
// rotates about it, so the accelerometers see rotation-induced (tangential and centripetal) accelerations
// although the tip does not move.
//   pivot-roll : q = q0 ⊗ Rx(A sin 2πft)          (thesis Fig. 3, rotation about x)
//   pivot-pitch: q = q0 ⊗ Ry(A sin 2πft)          (thesis Fig. 4, rotation about y)
//   pivot-cone : q = q0 ⊗ coning(A, 2πft)         (thesis Figs. 5–6, the tool axis z sweeps a cone of
//                                                  half-angle A about the vertical through the tip)
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/sim/coning.hpp"
#include "tiptrack/sim/jet_trajectory.hpp"
#include "tiptrack/sim/trajectory_builders.hpp"

namespace tiptrack::sim {
namespace {

enum class PivotKind { kRoll, kPitch, kCone };

class PivotTrajectory final : public JetTrajectory<PivotTrajectory> {
 public:
  PivotTrajectory(PivotKind kind, const TrajectoryOptions& o)
      : kind_(kind),
        tip_(o.origin_n),
        q0_(quat_from_euler(o.initial_euler_rad.x(), o.initial_euler_rad.y(), o.initial_euler_rad.z())),
        amplitude_(o.pivot_amplitude_rad),
        angular_frequency_(2.0 * M_PI * o.pivot_frequency_hz) {}

  template <class S>
  JetPose<S> tip_pose(const S& t) const {
    using std::sin;
    const S phase = angular_frequency_ * t;
    JetQuat<S> motion;
    switch (kind_) {
      case PivotKind::kRoll: motion = axis_angle(Vec3::UnitX(), amplitude_ * sin(phase)); break;
      case PivotKind::kPitch: motion = axis_angle(Vec3::UnitY(), amplitude_ * sin(phase)); break;
      case PivotKind::kCone: motion = coning_quaternion(amplitude_, phase); break;
    }
    return {promote<S>(tip_), promote<S>(q0_) * motion};
  }

  std::string name() const override {
    switch (kind_) {
      case PivotKind::kRoll: return "pivot-roll";
      case PivotKind::kPitch: return "pivot-pitch";
      case PivotKind::kCone: break;
    }
    return "pivot-cone";
  }

 private:
  PivotKind kind_;
  Vec3 tip_;
  Quat q0_;
  double amplitude_;
  double angular_frequency_;
};

std::unique_ptr<Trajectory> make_pivot(PivotKind kind, const TrajectoryOptions& o) {
  detail::require_positive(o.pivot_frequency_hz, "pivot_frequency_hz");
  detail::require_non_negative(o.pivot_amplitude_rad, "pivot_amplitude_rad");
  return std::make_unique<PivotTrajectory>(kind, o);
}

}  // namespace

std::unique_ptr<Trajectory> detail::make_pivot_roll(const TrajectoryOptions& o) { return make_pivot(PivotKind::kRoll, o); }
std::unique_ptr<Trajectory> detail::make_pivot_pitch(const TrajectoryOptions& o) { return make_pivot(PivotKind::kPitch, o); }
std::unique_ptr<Trajectory> detail::make_pivot_cone(const TrajectoryOptions& o) { return make_pivot(PivotKind::kCone, o); }

}  // namespace tiptrack::sim
