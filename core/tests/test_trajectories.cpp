// Trajectories: exact derivatives against central finite differences, the pivot motions keep the tip fixed,
// rigid-body transfer, closed forms, seeding and the factory.
#include <gtest/gtest.h>

#include "tiptrack/common/rotation.hpp"
#include "tiptrack/sim/coning.hpp"
#include "tiptrack/sim/rigid_body.hpp"
#include "tiptrack/sim/trajectory.hpp"

#include <cmath>
#include <functional>
#include <limits>

using namespace tiptrack;
using namespace tiptrack::sim;

namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();
const std::vector<double> kTimes = {0.37, 1.91, 4.23, 11.3, 13.7, 25.2};

/// Checks `exact` against the central difference of f at t. The truncation error of the central difference
/// with step h/2 is about (D(h) − D(h/2))/3 (Richardson), the rounding error about eps·|f|/h; the tolerance is
/// three times the former plus ten times the latter.
void expect_derivative(const std::function<Vec3(double)>& f, const Vec3& exact, double t, double h,
                       const std::string& what) {
  const Vec3 coarse = (f(t + h) - f(t - h)) / (2.0 * h);
  const Vec3 fine = (f(t + 0.5 * h) - f(t - 0.5 * h)) / h;
  const double scale = std::max({f(t).norm(), f(t + h).norm(), 1e-300});
  const double tolerance = (coarse - fine).norm() + 10.0 * kEps * scale / (0.5 * h) + 1e-14;
  EXPECT_LE((fine - exact).norm(), tolerance) << what << " at t = " << t << " (exact " << exact.transpose()
                                              << ", fd " << fine.transpose() << ")";
}

Vec3 quat_vector(const Quat& q) { return q.vec(); }

/// ω_b from finite differences of q: 2·vec(q* ⊗ q̇).
Vec3 fd_omega(const Trajectory& trajectory, double t, double h) {
  const Quat q = trajectory.tip_state(t).q_nb;
  const Quat qp = trajectory.tip_state(t + h).q_nb, qm = trajectory.tip_state(t - h).q_nb;
  const Eigen::Vector4d dq = (qp.coeffs() - qm.coeffs()) / (2.0 * h);
  const Quat q_dot(dq[3], dq[0], dq[1], dq[2]);
  return 2.0 * (q.conjugate() * q_dot).vec();
}

}  // namespace

TEST(Trajectories, NamesAreTheCliNames) {
  const std::vector<std::string> expected = {"static", "pivot-roll", "pivot-pitch", "pivot-cone", "coning",
                                             "planar-path", "hand-3d", "turntable-positions", "turntable-rate",
                                             "turntable-steps"};
  EXPECT_EQ(trajectory_names(), expected);
  for (const std::string& name : trajectory_names()) {
    EXPECT_EQ(make_trajectory(name, TrajectoryOptions{})->name(), name);
  }
}

TEST(Trajectories, UnknownNameListsTheValidOnes) {
  try {
    make_trajectory("figure-nine", TrajectoryOptions{});
    FAIL() << "no exception";
  } catch (const std::invalid_argument& error) {
    const std::string message = error.what();
    EXPECT_NE(message.find("figure-nine"), std::string::npos);
    EXPECT_NE(message.find("hand-3d"), std::string::npos);
    EXPECT_NE(message.find("turntable-steps"), std::string::npos);
  }
}

TEST(Trajectories, BadOptionsAreRejected) {
  TrajectoryOptions o;
  o.coning_frequency_hz = 0.0;
  EXPECT_THROW(make_trajectory("coning", o), std::invalid_argument);
  o = TrajectoryOptions{};
  o.turntable_axis_b = Vec3::Zero();
  EXPECT_THROW(make_trajectory("turntable-rate", o), std::invalid_argument);
  o = TrajectoryOptions{};
  o.turntable_dwell_s = 0.0;
  o.duration_s = 5.0;  // six transitions of 2 s do not fit
  EXPECT_THROW(make_trajectory("turntable-positions", o), std::invalid_argument);
}

TEST(Trajectories, DerivativesMatchFiniteDifferences) {
  const double h = 1e-4;  // s; tremor up to 17 Hz: truncation ~ h²(2πf)³A/6 ≈ 1e-7 relative
  for (const std::string& name : trajectory_names()) {
    const auto trajectory = make_trajectory(name, TrajectoryOptions{});
    for (const double t : kTimes) {
      const KinematicState s = trajectory->tip_state(t);
      expect_derivative([&](double x) { return trajectory->tip_state(x).position; }, s.velocity, t, h,
                        name + " velocity");
      expect_derivative([&](double x) { return trajectory->tip_state(x).velocity; }, s.acceleration, t, h,
                        name + " acceleration");
      expect_derivative([&](double x) { return trajectory->tip_state(x).omega_b; }, s.omega_dot_b, t, h,
                        name + " angular acceleration");
      // ω from the quaternion's finite difference, with the same Richardson-based tolerance.
      const Vec3 coarse = fd_omega(*trajectory, t, h), fine = fd_omega(*trajectory, t, 0.5 * h);
      EXPECT_LE((fine - s.omega_b).norm(), (coarse - fine).norm() + 20.0 * kEps / h) << name << " omega at " << t;
      EXPECT_NEAR(s.q_nb.norm(), 1.0, 4.0 * kEps) << name;
    }
  }
}

TEST(Trajectories, PivotsKeepTheTipFixedExactly) {
  TrajectoryOptions o;
  o.origin_n = Vec3(0.1, -0.2, 0.3);
  for (const std::string name : {"pivot-roll", "pivot-pitch", "pivot-cone"}) {
    const auto trajectory = make_trajectory(name, o);
    double max_rate = 0.0;
    for (double t = 0.0; t < 10.0; t += 0.0137) {
      const KinematicState s = trajectory->tip_state(t);
      EXPECT_EQ(s.position, o.origin_n) << name;
      EXPECT_EQ(s.velocity, Vec3::Zero()) << name;
      EXPECT_EQ(s.acceleration, Vec3::Zero()) << name;
      max_rate = std::max(max_rate, s.omega_b.norm());
    }
    EXPECT_GT(max_rate, 0.5) << name << " does not rotate";  // 20° at 0.5 Hz: peak ≈ 1.1 rad/s
  }
}

TEST(Trajectories, PivotAxesAreThoseOfTheThesisFigures) {
  const TrajectoryOptions o;
  const Vec3 roll_rate = make_trajectory("pivot-roll", o)->tip_state(0.0).omega_b;
  EXPECT_NEAR(roll_rate.x(), o.pivot_amplitude_rad * 2.0 * M_PI * o.pivot_frequency_hz, 1e-14);
  EXPECT_EQ(roll_rate.y(), 0.0);
  const Vec3 pitch_rate = make_trajectory("pivot-pitch", o)->tip_state(0.0).omega_b;
  EXPECT_NEAR(pitch_rate.y(), o.pivot_amplitude_rad * 2.0 * M_PI * o.pivot_frequency_hz, 1e-14);
  // pivot-cone: the tool axis keeps the half-angle from the vertical.
  const auto cone = make_trajectory("pivot-cone", o);
  for (const double t : kTimes) {
    const Vec3 tool_axis_n = cone->tip_state(t).q_nb * Vec3::UnitZ();
    EXPECT_NEAR(std::acos(tool_axis_n.z()), o.pivot_amplitude_rad, 1e-12);
  }
}

TEST(Trajectories, ConingRateHasTheClosedForm) {
  const TrajectoryOptions o;  // 1°, 10 Hz
  const auto coning = make_trajectory("coning", o);
  const double a = o.coning_half_angle_rad, w = 2.0 * M_PI * o.coning_frequency_hz;
  for (const double t : kTimes) {
    const KinematicState tip = coning->tip_state(t);
    const Vec3 expected(-w * std::sin(a) * std::sin(w * t), w * std::sin(a) * std::cos(w * t), -w * (1.0 - std::cos(a)));
    EXPECT_LT((tip.omega_b - expected).norm(), 1e-13 * w);
    // The IMU origin does not move.
    const KinematicState imu = imu_point_state(tip, o.tip_offset_b);
    EXPECT_LT(imu.position.norm(), 1e-15);
    EXPECT_LT(imu.velocity.norm(), 1e-14);
    EXPECT_LT(imu.acceleration.norm(), 1e-12);
  }
}

TEST(Trajectories, ImuPointStateIsTheDerivativeOfTheImuPosition) {
  const Vec3 lever(0.01, -0.02, 0.15);
  for (const std::string name : {"hand-3d", "planar-path", "pivot-cone", "turntable-steps"}) {
    const auto trajectory = make_trajectory(name, TrajectoryOptions{});
    const auto imu = [&](double t) { return imu_point_state(trajectory->tip_state(t), lever); };
    for (const double t : kTimes) {
      const KinematicState s = imu(t);
      const KinematicState tip = trajectory->tip_state(t);
      EXPECT_LT((s.position + s.q_nb * lever - tip.position).norm(), 1e-15) << name;
      expect_derivative([&](double x) { return imu(x).position; }, s.velocity, t, 1e-4, name + " imu velocity");
      expect_derivative([&](double x) { return imu(x).velocity; }, s.acceleration, t, 1e-4, name + " imu accel");
      // The inverse transfer gives the tip back.
      const KinematicState back = tip_point_state(s, lever);
      EXPECT_LT((back.acceleration - tip.acceleration).norm(), 1e-12) << name;
    }
  }
}

TEST(Trajectories, SeedsAreDeterministic) {
  TrajectoryOptions a, b;
  a.seed = b.seed = 7;
  TrajectoryOptions c;
  c.seed = 8;
  for (const std::string name : {"hand-3d", "planar-path"}) {
    const KinematicState sa = make_trajectory(name, a)->tip_state(3.3);
    const KinematicState sb = make_trajectory(name, b)->tip_state(3.3);
    const KinematicState sc = make_trajectory(name, c)->tip_state(3.3);
    EXPECT_EQ(sa.position, sb.position) << name;
    EXPECT_EQ(sa.q_nb.coeffs(), sb.q_nb.coeffs()) << name;
    EXPECT_NE(sa.position, sc.position) << name;
  }
}

TEST(Trajectories, HandMotionStaysWithinItsBounds) {
  const TrajectoryOptions o;
  const auto hand = make_trajectory("hand-3d", o);
  const double position_bound = o.hand_position_amplitude_m + o.tremor_position_amplitude_m;
  double max_excursion = 0.0;
  for (double t = 0.0; t < 60.0; t += 0.01) {
    const KinematicState s = hand->tip_state(t);
    max_excursion = std::max(max_excursion, s.position.cwiseAbs().maxCoeff());
    const Vec3 rpy = euler_from_quat(s.q_nb);
    EXPECT_LE(std::abs(rpy.y()), o.hand_attitude_amplitude_rad + 3.0 * o.tremor_attitude_amplitude_rad);
  }
  EXPECT_LE(max_excursion, position_bound);
  EXPECT_GT(max_excursion, 0.3 * position_bound);  // it does move on the scale asked for
}

TEST(Trajectories, PlanarPathStaysOnTheTableAndTilted) {
  const TrajectoryOptions o;
  const auto path = make_trajectory("planar-path", o);
  double x_min = 1, x_max = -1;
  for (double t = 0.0; t < o.path_period_s; t += 0.01) {
    const KinematicState s = path->tip_state(t);
    EXPECT_EQ(s.position.z(), o.origin_n.z());
    EXPECT_EQ(s.velocity.z(), 0.0);
    x_min = std::min(x_min, s.position.x());
    x_max = std::max(x_max, s.position.x());
    const double tilt = std::acos((s.q_nb * Vec3::UnitZ()).z());
    EXPECT_NEAR(tilt, o.path_tilt_rad, 2.0 * o.path_attitude_variation_rad + 3 * o.tremor_attitude_amplitude_rad);
  }
  EXPECT_NEAR(x_max - x_min, o.path_extent_m, 2.0 * o.tremor_position_amplitude_m + 1e-3);
}

TEST(Trajectories, TurntableStepsHoldTheirRatesAndJoinSmoothly) {
  const TrajectoryOptions o;  // dwell 10 s, transition 2 s
  const auto steps = make_trajectory("turntable-steps", o);
  const double block = o.turntable_dwell_s + o.turntable_transition_s;
  for (std::size_t j = 0; j < o.turntable_step_rates_rad_s.size(); ++j) {
    const Vec3 rate = steps->tip_state(j * block + 0.5 * o.turntable_dwell_s).omega_b;
    EXPECT_NEAR(rate.z(), o.turntable_step_rates_rad_s[j], 1e-13);
    EXPECT_NEAR(rate.head<2>().norm(), 0.0, 1e-14);
    // Rate and angular acceleration are continuous at both joints of the transition (C²).
    for (const double joint : {j * block + o.turntable_dwell_s, (j + 1) * block}) {
      const KinematicState before = steps->tip_state(joint - 1e-9), after = steps->tip_state(joint + 1e-9);
      EXPECT_NEAR(before.omega_b.z(), after.omega_b.z(), 1e-9);
      EXPECT_NEAR(before.omega_dot_b.z(), after.omega_dot_b.z(), 1e-6);
      EXPECT_LT(rotation_angle_between(before.q_nb, after.q_nb), 1e-8);
    }
  }
}

TEST(Trajectories, TurntablePositionsDwellAtEachOrientation) {
  const TrajectoryOptions o;
  const auto positions = make_trajectory("turntable-positions", o);
  const double block = o.turntable_dwell_s + o.turntable_transition_s;
  for (std::size_t i = 0; i < o.turntable_positions_euler_rad.size(); ++i) {
    const Vec3& e = o.turntable_positions_euler_rad[i];
    const KinematicState s = positions->tip_state(i * block + 0.5 * o.turntable_dwell_s);
    EXPECT_LT(rotation_angle_between(s.q_nb, quat_from_euler(e.x(), e.y(), e.z())), 1e-14);
    EXPECT_EQ(s.omega_b, Vec3::Zero());
    // The transition ends exactly on the next orientation.
    const Vec3& next = o.turntable_positions_euler_rad[(i + 1) % o.turntable_positions_euler_rad.size()];
    const Quat arrived = positions->tip_state((i + 1) * block - 1e-12).q_nb;
    EXPECT_LT(rotation_angle_between(arrived, quat_from_euler(next.x(), next.y(), next.z())), 1e-9);
  }
}
