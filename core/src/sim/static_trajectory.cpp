// static: the tool at rest, tip at origin_n, attitude from initial_euler_rad (zero: vertical, tip down).
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/sim/jet_trajectory.hpp"
#include "tiptrack/sim/trajectory_builders.hpp"

namespace tiptrack::sim {
namespace {

class StaticTrajectory final : public JetTrajectory<StaticTrajectory> {
 public:
  explicit StaticTrajectory(const TrajectoryOptions& o)
      : origin_(o.origin_n), q0_(quat_from_euler(o.initial_euler_rad.x(), o.initial_euler_rad.y(), o.initial_euler_rad.z())) {}

  template <class S>
  JetPose<S> tip_pose(const S& /*t*/) const {
    return {promote<S>(origin_), promote<S>(q0_)};
  }
  std::string name() const override { return "static"; }

 private:
  Vec3 origin_;
  Quat q0_;
};

}  // namespace

std::unique_ptr<Trajectory> detail::make_static(const TrajectoryOptions& options) {
  return std::make_unique<StaticTrajectory>(options);
}

}  // namespace tiptrack::sim
