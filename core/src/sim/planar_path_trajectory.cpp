// planar-path: a pre-designed closed path traced by hand with the tip on a table plane (thesis §2.3.4 and the
// tool-tracking trial of §3.3.5). The tip follows a figure of eight on the plane z = origin_n.z,
//   p(t) = origin + [a sin Ωt, b sin 2Ωt, 0] + tremor (x, y),   a = extent/2, b = extent/3, Ω = 2π/period,
// while the tool is held tilted by path_tilt_rad (pitch about body y, tip ahead of the hand) with a slow,
// seeded wobble of roll/pitch/yaw (0.05–0.3 Hz, bounded by path_attitude_variation_rad) and tremor on top.
// The tip stays on the plane: the tremor displaces it along the plane only.
#include "tiptrack/sim/jet_trajectory.hpp"
#include "tiptrack/sim/sinusoid_sum.hpp"
#include "tiptrack/sim/trajectory_builders.hpp"
#include "tiptrack/sim/tremor.hpp"

namespace tiptrack::sim {
namespace {

class PlanarPathTrajectory final : public JetTrajectory<PlanarPathTrajectory> {
 public:
  explicit PlanarPathTrajectory(const TrajectoryOptions& o)
      : origin_(o.origin_n),
        base_euler_(o.initial_euler_rad + Vec3(0.0, o.path_tilt_rad, 0.0)),
        half_extent_x_(0.5 * o.path_extent_m),
        half_extent_y_(o.path_extent_m / 3.0),
        path_angular_frequency_(2.0 * M_PI / o.path_period_s) {
    std::mt19937_64 rng(o.seed);
    wobble_ = SinusoidSum3::random(rng, 2, 0.05, 0.3, o.path_attitude_variation_rad, SinusoidSum::Weighting::kRandom);
    tremor_ = Tremor(rng, o);
  }

  template <class S>
  JetPose<S> tip_pose(const S& t) const {
    using std::sin;
    const S phase = path_angular_frequency_ * t;
    const JetVec3<S> tremor_offset = tremor_.position_offset(t);
    const JetVec3<S> position{origin_.x() + half_extent_x_ * sin(phase) + tremor_offset[0],
                              origin_.y() + half_extent_y_ * sin(2.0 * phase) + tremor_offset[1],
                              S(origin_.z())};
    const JetQuat<S> hand = euler_zyx(base_euler_.x() + wobble_.axis[0](t), base_euler_.y() + wobble_.axis[1](t),
                                      base_euler_.z() + wobble_.axis[2](t));
    return {position, hand * tremor_.attitude_offset(t)};
  }
  std::string name() const override { return "planar-path"; }

 private:
  Vec3 origin_;
  Vec3 base_euler_;
  double half_extent_x_;
  double half_extent_y_;
  double path_angular_frequency_;
  SinusoidSum3 wobble_;
  Tremor tremor_;
};

}  // namespace

std::unique_ptr<Trajectory> detail::make_planar_path(const TrajectoryOptions& o) {
  require_positive(o.path_period_s, "path_period_s");
  require_non_negative(o.path_extent_m, "path_extent_m");
  require_non_negative(o.path_attitude_variation_rad, "path_attitude_variation_rad");
  if (std::abs(o.path_tilt_rad) + o.path_attitude_variation_rad + o.tremor_attitude_amplitude_rad >= 0.5 * M_PI) {
    throw std::invalid_argument("path_tilt_rad plus its variation must stay below 90 degrees");
  }
  require_non_negative(o.tremor_position_amplitude_m, "tremor_position_amplitude_m");
  require_non_negative(o.tremor_attitude_amplitude_rad, "tremor_attitude_amplitude_rad");
  require_positive(o.tremor_min_frequency_hz, "tremor_min_frequency_hz");
  return std::make_unique<PlanarPathTrajectory>(o);
}

}  // namespace tiptrack::sim
