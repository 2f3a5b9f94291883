#pragma once
// Base of the trajectories written once as a template on the scalar: the derived class provides
//   template <class S> JetPose<S> tip_pose(const S& t) const;
// (tip position in nav and q_nb) and JetTrajectory evaluates it on Jet2::variable(t) to get exact velocity,
// acceleration, ω_b and ω̇_b (see jet_pose.hpp for ω_b = 2 vec(q* ⊗ q̇), ω̇_b = 2 vec(q* ⊗ q̈)).
#include "tiptrack/sim/jet_pose.hpp"
#include "tiptrack/sim/trajectory.hpp"

namespace tiptrack::sim {

template <class Derived>
class JetTrajectory : public Trajectory {
 public:
  KinematicState tip_state(double t) const final {
    return kinematic_state_from_jets(static_cast<const Derived&>(*this).tip_pose(Jet2::variable(t)));
  }
};

/// Tip position of a body whose IMU origin is at `imu_position`: p_P = p_A + C r (thesis eq. 2.10).
template <class S>
JetVec3<S> tip_from_imu_position(const JetVec3<S>& imu_position, const JetQuat<S>& q_nb, const Vec3& tip_offset_b) {
  return imu_position + rotate(q_nb, tip_offset_b);
}

}  // namespace tiptrack::sim
