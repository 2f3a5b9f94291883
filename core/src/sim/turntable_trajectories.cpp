// Turntable profiles. The IMU origin sits at the table's centre (origin_n) and does not translate; the tip
// (tip_offset_b from the IMU) follows from p_P = p_A + C r (thesis eq. 2.10).
//   turntable-rate     : q = q0 ⊗ R_axis(ω t), constant rate about the body axis turntable_axis_b.
//   turntable-steps    : q = q0 ⊗ R_axis(θ(t)); the rate holds each level of turntable_step_rates_rad_s for
//                        dwell_s, then moves to the next over transition_s along the quintic smoothstep
//                        (rate C², see smoothstep.hpp); after the last level it holds it.
//                        θ(t) in a transition = θ_j + r_j T_d + T_t (r_j τ + (r_{j+1} − r_j) S(τ)), S = ∫s.
//   turntable-positions: dwell at each orientation q_i of turntable_positions_euler_rad, then rotate to the
//                        next (cyclically) as q_i ⊗ exp(s(τ) φ_i), φ_i = rotvec(q_i* ⊗ q_{i+1}), with the
//                        quintic smoothstep s, so rate and angular acceleration are continuous.
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/sim/jet_trajectory.hpp"
#include "tiptrack/sim/smoothstep.hpp"
#include "tiptrack/sim/trajectory_builders.hpp"

#include <cmath>
#include <sstream>

namespace tiptrack::sim {
namespace {

Quat base_attitude(const TrajectoryOptions& o) {
  return quat_from_euler(o.initial_euler_rad.x(), o.initial_euler_rad.y(), o.initial_euler_rad.z());
}

Vec3 unit_axis(const Vec3& axis) {
  if (!(axis.norm() > 0.0)) throw std::invalid_argument("turntable_axis_b must be a non-zero vector");
  return axis.normalized();
}

class TurntableRateTrajectory final : public JetTrajectory<TurntableRateTrajectory> {
 public:
  explicit TurntableRateTrajectory(const TrajectoryOptions& o)
      : centre_(o.origin_n), tip_offset_b_(o.tip_offset_b), q0_(base_attitude(o)),
        axis_(unit_axis(o.turntable_axis_b)), rate_(o.turntable_rate_rad_s) {}

  template <class S>
  JetPose<S> tip_pose(const S& t) const {
    const JetQuat<S> q = promote<S>(q0_) * axis_angle(axis_, rate_ * t);
    return {tip_from_imu_position(promote<S>(centre_), q, tip_offset_b_), q};
  }
  std::string name() const override { return "turntable-rate"; }

 private:
  Vec3 centre_, tip_offset_b_;
  Quat q0_;
  Vec3 axis_;
  double rate_;
};

class TurntableStepsTrajectory final : public JetTrajectory<TurntableStepsTrajectory> {
 public:
  TurntableStepsTrajectory(const TrajectoryOptions& o, double dwell_s)
      : centre_(o.origin_n), tip_offset_b_(o.tip_offset_b), q0_(base_attitude(o)),
        axis_(unit_axis(o.turntable_axis_b)), rates_(o.turntable_step_rates_rad_s), dwell_(dwell_s),
        transition_(o.turntable_transition_s) {
    block_start_angle_.resize(rates_.size());
    double angle = 0.0;
    for (std::size_t j = 0; j < rates_.size(); ++j) {
      block_start_angle_[j] = angle;
      if (j + 1 < rates_.size()) angle += rates_[j] * (dwell_ + transition_) + 0.5 * (rates_[j + 1] - rates_[j]) * transition_;
    }
  }

  template <class S>
  S angle(const S& t) const {
    const double block = dwell_ + transition_;
    const double tv = value_of(t);
    if (tv <= 0.0) return rates_.front() * t;
    const std::size_t last = rates_.size() - 1;
    const std::size_t j = std::min(static_cast<std::size_t>(std::floor(tv / block)), last);
    const S local = t - static_cast<double>(j) * block;
    if (j == last || value_of(local) <= dwell_) return block_start_angle_[j] + rates_[j] * local;
    const S tau = (local - dwell_) / transition_;
    return block_start_angle_[j] + rates_[j] * dwell_ +
           transition_ * (rates_[j] * tau + (rates_[j + 1] - rates_[j]) * smoothstep5_integral(tau));
  }

  template <class S>
  JetPose<S> tip_pose(const S& t) const {
    const JetQuat<S> q = promote<S>(q0_) * axis_angle(axis_, angle(t));
    return {tip_from_imu_position(promote<S>(centre_), q, tip_offset_b_), q};
  }
  std::string name() const override { return "turntable-steps"; }

 private:
  Vec3 centre_, tip_offset_b_;
  Quat q0_;
  Vec3 axis_;
  std::vector<double> rates_;
  std::vector<double> block_start_angle_;
  double dwell_, transition_;
};

class TurntablePositionsTrajectory final : public JetTrajectory<TurntablePositionsTrajectory> {
 public:
  TurntablePositionsTrajectory(const TrajectoryOptions& o, double dwell_s)
      : centre_(o.origin_n), tip_offset_b_(o.tip_offset_b), dwell_(dwell_s), transition_(o.turntable_transition_s) {
    for (const Vec3& e : o.turntable_positions_euler_rad) positions_.push_back(quat_from_euler(e.x(), e.y(), e.z()));
    for (std::size_t i = 0; i < positions_.size(); ++i) {
      const Quat& next = positions_[(i + 1) % positions_.size()];
      const Vec3 phi = rotvec_from_quat(positions_[i].conjugate() * next);
      const double angle = phi.norm();
      transition_axis_.push_back(angle > 0.0 ? Vec3(phi / angle) : Vec3::UnitZ());
      transition_angle_.push_back(angle);
    }
  }

  template <class S>
  JetPose<S> tip_pose(const S& t) const {
    const double block = dwell_ + transition_;
    const double tv = value_of(t);
    const double cycles = std::floor(tv / block);
    const long n = static_cast<long>(positions_.size());
    const std::size_t i = tv <= 0.0 ? 0 : static_cast<std::size_t>(((static_cast<long>(cycles) % n) + n) % n);
    const S local = tv <= 0.0 ? S(0.0) : t - cycles * block;
    JetQuat<S> q = promote<S>(positions_[i]);
    if (value_of(local) > dwell_) {
      const S s = smoothstep5((local - dwell_) / transition_);
      q = q * axis_angle(transition_axis_[i], transition_angle_[i] * s);
    }
    return {tip_from_imu_position(promote<S>(centre_), q, tip_offset_b_), q};
  }
  std::string name() const override { return "turntable-positions"; }

 private:
  Vec3 centre_, tip_offset_b_;
  std::vector<Quat> positions_;
  std::vector<Vec3> transition_axis_;
  std::vector<double> transition_angle_;
  double dwell_, transition_;
};

/// dwell_s, or (when dwell_s <= 0) the dwell that makes `blocks` dwells and `transitions` transitions fill
/// duration_s.
double resolve_dwell(const TrajectoryOptions& o, std::size_t blocks, std::size_t transitions) {
  detail::require_positive(o.turntable_transition_s, "turntable_transition_s");
  if (o.turntable_dwell_s > 0.0) return o.turntable_dwell_s;
  const double dwell = (o.duration_s - static_cast<double>(transitions) * o.turntable_transition_s) /
                       static_cast<double>(blocks);
  if (!(dwell > 0.0)) {
    std::ostringstream message;
    message << "duration_s " << o.duration_s << " is too short for " << transitions << " transitions of "
            << o.turntable_transition_s << " s";
    throw std::invalid_argument(message.str());
  }
  return dwell;
}

}  // namespace

std::unique_ptr<Trajectory> detail::make_turntable_rate(const TrajectoryOptions& o) {
  return std::make_unique<TurntableRateTrajectory>(o);
}

std::unique_ptr<Trajectory> detail::make_turntable_steps(const TrajectoryOptions& o) {
  if (o.turntable_step_rates_rad_s.empty()) throw std::invalid_argument("turntable_step_rates_rad_s is empty");
  const std::size_t levels = o.turntable_step_rates_rad_s.size();
  return std::make_unique<TurntableStepsTrajectory>(o, resolve_dwell(o, levels, levels - 1));
}

std::unique_ptr<Trajectory> detail::make_turntable_positions(const TrajectoryOptions& o) {
  if (o.turntable_positions_euler_rad.empty()) throw std::invalid_argument("turntable_positions_euler_rad is empty");
  const std::size_t positions = o.turntable_positions_euler_rad.size();
  // One cycle (each position once, each followed by its transition) fills the duration.
  const double dwell = o.turntable_dwell_s > 0.0
                           ? o.turntable_dwell_s
                           : resolve_dwell(o, positions, positions);
  return std::make_unique<TurntablePositionsTrajectory>(o, dwell);
}

}  // namespace tiptrack::sim
