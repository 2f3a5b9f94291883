#include "tiptrack/sim/rigid_body.hpp"

namespace tiptrack::sim {

KinematicState offset_point_state(const KinematicState& state, const Vec3& offset_b) {
  const Mat3 c_nb = state.q_nb.toRotationMatrix();
  const Vec3& w = state.omega_b;
  const Vec3 w_cross_d = w.cross(offset_b);
  KinematicState out = state;
  out.position = state.position + c_nb * offset_b;                                       // thesis eq. 2.10
  out.velocity = state.velocity + c_nb * w_cross_d;                                      // thesis eq. 2.15
  out.acceleration = state.acceleration + c_nb * (state.omega_dot_b.cross(offset_b) + w.cross(w_cross_d));  // eq. 2.20
  return out;
}

KinematicState imu_point_state(const KinematicState& tip, const Vec3& tip_offset_b) {
  return offset_point_state(tip, -tip_offset_b);
}

KinematicState tip_point_state(const KinematicState& imu, const Vec3& tip_offset_b) {
  return offset_point_state(imu, tip_offset_b);
}

}  // namespace tiptrack::sim
