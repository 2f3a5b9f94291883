// The algebra of the thesis' EKFs against numerical differentiation: ∂(C a)/∂q (eq. 4.7, with the printed
// typos shown to be typos), the transition matrices of §4.1 (eq. 4.6, 4.11, 4.12) and §4.2 (eq. 4.19–4.23,
// with the sign of eq. 4.21 shown to be wrong), the quaternion matrices of eq. 2.45, and the mechanization.
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/fusion/modified_ekf.hpp"
#include "tiptrack/fusion/thesis_ekf.hpp"
#include "tiptrack/fusion/thesis_ekf_equations.hpp"
#include "tiptrack/fusion/thesis_ekf_mechanization.hpp"
#include "tiptrack/nav/tip_navigator.hpp"
#include "tiptrack/sim/imu_synthesizer.hpp"
#include "tiptrack/sim/trajectory.hpp"

#include <gtest/gtest.h>

#include <functional>
#include <memory>
#include <random>

namespace tiptrack::fusion {
namespace {

const Vec3 kGravity(0.0, 0.0, kStandardGravity);

template <int M, int N>
Eigen::Matrix<double, M, N> numerical_jacobian(const std::function<Eigen::Matrix<double, M, 1>(const Eigen::Matrix<double, N, 1>&)>& f,
                                               const Eigen::Matrix<double, N, 1>& x, double step = 1e-6) {
  Eigen::Matrix<double, M, N> j;
  for (int i = 0; i < N; ++i) {
    Eigen::Matrix<double, N, 1> plus = x, minus = x;
    plus[i] += step;
    minus[i] -= step;
    j.col(i) = (f(plus) - f(minus)) / (2.0 * step);
  }
  return j;
}

struct Draws {
  std::mt19937_64 rng{7};
  std::normal_distribution<double> normal{0.0, 1.0};
  Vec3 vec(double scale) { return scale * Vec3(normal(rng), normal(rng), normal(rng)); }
  Vec4 quaternion() { return Vec4(normal(rng), normal(rng), normal(rng), normal(rng)).normalized(); }
};

TEST(ThesisEkfEquations, DcmOfEq239IsTheRotationMatrixAndQAndLambdaAreTheProducts) {
  Draws d;
  for (int trial = 0; trial < 20; ++trial) {
    const Vec4 q = d.quaternion();
    const Quat qq = quat_from_wxyz(q);
    EXPECT_LT((thesis_dcm(q) - qq.toRotationMatrix()).norm(), 1e-14);
    const Vec4 p = d.quaternion();
    EXPECT_LT((quaternion_left_matrix(q) * p - wxyz(qq * quat_from_wxyz(p))).norm(), 1e-14);
    const Vec3 w = d.vec(2.0);
    const Quat pure(0.0, w.x(), w.y(), w.z());
    EXPECT_LT((quaternion_rate_matrix(w) * q - wxyz(qq * pure)).norm(), 1e-14);  // Λ q = q ⊗ [0, ω]
    // Eq. 2.43, written out, from the same Λ.
    const Vec4 qdot = 0.5 * quaternion_rate_matrix(w) * q;
    EXPECT_NEAR(qdot[0], -0.5 * (q[1] * w.x() + q[2] * w.y() + q[3] * w.z()), 1e-15);
    EXPECT_NEAR(qdot[1], 0.5 * (q[0] * w.x() - q[3] * w.y() + q[2] * w.z()), 1e-15);
    EXPECT_NEAR(qdot[2], 0.5 * (q[3] * w.x() + q[0] * w.y() - q[1] * w.z()), 1e-15);
    EXPECT_NEAR(qdot[3], -0.5 * (q[2] * w.x() - q[1] * w.y() - q[0] * w.z()), 1e-15);
  }
}

TEST(ThesisEkfEquations, DcmJacobianOfEq47MatchesCentralDifferences) {
  Draws d;
  for (int trial = 0; trial < 20; ++trial) {
    const Vec4 q = trial % 2 ? d.quaternion() : Vec4(d.quaternion() * 1.3);  // the form is homogeneous: any q
    const Vec3 a = d.vec(5.0);
    const auto f = [&](const Vec4& x) -> Vec3 { return thesis_dcm(x) * a; };
    const Mat34 numeric = numerical_jacobian<3, 4>(f, q);
    EXPECT_LT((dcm_times_vector_jacobian(q, a) - numeric).cwiseAbs().maxCoeff(), 1e-8) << trial;
  }
}

TEST(ThesisEkfEquations, PrintedEq47DiffersFromTheDerivativeInExactlyTwoEntries) {
  Draws d;
  const Vec4 q = d.quaternion();
  const Vec3 a = d.vec(5.0);
  const Mat34 diff = dcm_times_vector_jacobian_as_printed(q, a) - dcm_times_vector_jacobian(q, a);
  int wrong = 0;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 4; ++j) {
      if (std::abs(diff(i, j)) > 1e-12) ++wrong;
    }
  }
  EXPECT_EQ(wrong, 2);
  // Row 2 (index 1), ∂/∂q1: −q4 a3 printed for −q2 a3; ∂/∂q4: −q1 a3 printed for +q3 a3.
  EXPECT_NEAR(diff(1, 0), 2.0 * (-q[3] * a[2] + q[1] * a[2]), 1e-12);
  EXPECT_NEAR(diff(1, 3), 2.0 * (-q[0] * a[2] - q[2] * a[2]), 1e-12);
  // The α after eq. 4.22: rows 2 and 3 misprinted, row 1 right.
  const Vec3 w = d.vec(2.0);
  const Vec3 alpha = thesis_alpha_as_printed(w, a);
  EXPECT_NEAR(alpha[0], w.cross(a)[0], 1e-14);
  EXPECT_GT(std::abs(alpha[1] - w.cross(a)[1]) + std::abs(alpha[2] - w.cross(a)[2]), 1e-3);
}

TEST(ThesisEkfEquations, AttitudeCovarianceMapsRoundTrip) {
  Draws d;
  const Vec4 q = d.quaternion();
  Mat3 attitude;
  attitude << 4e-4, 1e-5, -2e-5, 1e-5, 2e-4, 3e-6, -2e-5, 3e-6, 9e-4;
  const Mat4 pq = quaternion_covariance_from_attitude(q, attitude);
  EXPECT_LT((attitude_covariance_from_quaternion(q, pq) - attitude).norm(), 1e-16);
  EXPECT_LT((pq * q).norm(), 1e-16);  // tangent to the unit sphere
}

/// Thesis eq. 4.12 as a map of X = [r, v, q] (q unnormalized), for one step with input a, ω.
ThesisEkf::StateVector first_order_step(const ThesisEkf::StateVector& x, const Vec3& a, const Vec3& w, double dt) {
  ThesisEkf::StateVector out;
  out.segment<3>(0) = x.segment<3>(0) + dt * x.segment<3>(3);
  out.segment<3>(3) = x.segment<3>(3) + dt * (thesis_dcm(x.segment<4>(6)) * a + kGravity);
  out.segment<4>(6) = (Mat4::Identity() + 0.5 * dt * quaternion_rate_matrix(w)) * x.segment<4>(6);
  return out;
}

TEST(ThesisEkfJacobian, TransitionMatrixOfEq46Is412Differentiated) {
  Draws d;
  for (int trial = 0; trial < 10; ++trial) {
    ThesisEkf::StateVector x;
    x << d.vec(0.2), d.vec(0.5), d.quaternion();
    const Vec3 a = d.vec(6.0) - kGravity, w = d.vec(3.0);
    const double dt = 0.01;
    const auto f = [&](const ThesisEkf::StateVector& y) -> ThesisEkf::StateVector { return first_order_step(y, a, w, dt); };
    const ThesisEkf::Covariance numeric = numerical_jacobian<10, 10>(f, x);
    const ThesisEkf::Covariance analytic = ThesisEkf::transition_matrix(x.segment<4>(6), a, w, dt);
    EXPECT_LT((analytic - numeric).cwiseAbs().maxCoeff(), 1e-9) << trial;
  }
}

TEST(ThesisEkfJacobian, FirstOrderMechanizationIsEq412WithEq223) {
  // The kFirstOrder mechanization over one increment is first_order_step with a = f + ω̇×r + ω×(ω×r) from
  // the interval means, then q normalized.
  const Vec3 lever(0.01, -0.02, 0.15);
  ThesisMechanization mech(ThesisPropagation::kFirstOrder, lever, nav::StrapdownOptions{});
  mech.reset(Vec3(0.1, 0.2, -0.3));
  const TipKinematicState start{0, Vec3(0.1, 0.2, 0.3), Vec3(0.05, -0.02, 0.01), quat_from_euler(0.3, -0.2, 1.0)};
  ImuIncrement first{10'000'000, 0.01, Vec3(0.002, -0.001, 0.003), Vec3(0.01, 0.02, -0.098), 25.0};
  ImuIncrement second{20'000'000, 0.01, Vec3(0.0025, -0.0012, 0.0028), Vec3(0.012, 0.019, -0.097), 25.0};
  const ThesisMechanizationStep s1 = mech.step(start, first);
  const TipKinematicState middle{first.t_ns, start.position_n + s1.delta_position_n, start.velocity_n + s1.delta_velocity_n, s1.q_end};
  const ThesisMechanizationStep s2 = mech.step(middle, second);
  const Vec3 w = second.delta_theta / 0.01, f = second.delta_velocity / 0.01;
  const Vec3 wdot = (second.delta_theta - first.delta_theta) / (0.01 * 0.01);
  const Vec3 a = f + wdot.cross(lever) + w.cross(w.cross(lever));
  ThesisEkf::StateVector x;
  x << middle.position_n, middle.velocity_n, wxyz(middle.q_nb);
  const ThesisEkf::StateVector expected = first_order_step(x, a, w, 0.01);
  EXPECT_LT((s2.tip_specific_force_b - a).norm(), 1e-12);
  EXPECT_LT((middle.position_n + s2.delta_position_n - expected.segment<3>(0)).norm(), 1e-15);
  EXPECT_LT((middle.velocity_n + s2.delta_velocity_n - expected.segment<3>(3)).norm(), 1e-14);
  EXPECT_LT((wxyz(s2.q_end) - expected.segment<4>(6).normalized()).norm(), 1e-15);
}

/// Eq. 4.14–4.15 as a map of X = [Δr, Δv, q]: Δv_{k+1} = Δv_k + T C_k a_k − T' C_{k−1} a_{k−1} + (T − T') g
/// with C_{k−1} = C_k − ΔC_k, ΔC_k = sign · T' C_k Ω' (eq. 4.21; the thesis prints sign = −1).
ModifiedEkf::StateVector modified_step(const ModifiedEkf::StateVector& x, const Vec3& a, const Vec3& w, double dt,
                                       const Vec3& a_prev, const Vec3& w_prev, double dt_prev, double sign) {
  ModifiedEkf::StateVector out;
  const Mat3 c = thesis_dcm(x.segment<4>(6));
  const Mat3 c_prev = c - sign * dt_prev * c * skew(w_prev);
  out.segment<3>(0) = x.segment<3>(0) + dt * x.segment<3>(3);
  out.segment<3>(3) = x.segment<3>(3) + dt * c * a - dt_prev * c_prev * a_prev + (dt - dt_prev) * kGravity;
  out.segment<4>(6) = (Mat4::Identity() + 0.5 * dt * quaternion_rate_matrix(w)) * x.segment<4>(6);
  return out;
}

TEST(ModifiedEkfJacobian, TransitionMatrixOfEq419MatchesTheDiscreteModelWithTheSignOfEq238) {
  Draws d;
  for (int trial = 0; trial < 10; ++trial) {
    ModifiedEkf::StateVector x;
    x << d.vec(1e-3), d.vec(1e-2), d.quaternion();
    const Vec3 a = d.vec(3.0) - kGravity, a_prev = a + d.vec(0.2), w = d.vec(3.0), w_prev = w + d.vec(0.1);
    const double dt = 0.01, dt_prev = trial % 2 ? 0.01 : 0.0105;
    const ModifiedEkf::Covariance analytic = ModifiedEkf::transition_matrix(x.segment<4>(6), a, w, dt, a_prev, w_prev, dt_prev);
    const auto corrected = [&](const ModifiedEkf::StateVector& y) -> ModifiedEkf::StateVector {
      return modified_step(y, a, w, dt, a_prev, w_prev, dt_prev, +1.0);
    };
    const auto as_printed = [&](const ModifiedEkf::StateVector& y) -> ModifiedEkf::StateVector {
      return modified_step(y, a, w, dt, a_prev, w_prev, dt_prev, -1.0);
    };
    EXPECT_LT((analytic - numerical_jacobian<10, 10>(corrected, x)).cwiseAbs().maxCoeff(), 1e-9) << trial;
    // ΔC = −T C Ω (eq. 4.21 as printed) gives a different matrix: the sign matters at the T² α term.
    const double printed_error = (analytic - numerical_jacobian<10, 10>(as_printed, x)).cwiseAbs().maxCoeff();
    EXPECT_GT(printed_error, 1e-5) << trial;
  }
}

TEST(ModifiedEkfJacobian, EquationFourTwentyOneSignAgreesWithTheExactPreviousAttitude) {
  // ΔC_k a_{k−1} with C_{k−1} the exact attitude one step back, C_k exp(−φ')ᵀ… i.e. C(q ⊗ exp(−φ')): its
  // derivative with respect to q matches the sign-corrected Jacobian to O(T'³), not the printed one.
  Draws d;
  const Vec4 q = d.quaternion();
  const Vec3 a = d.vec(3.0) - kGravity, a_prev = a + d.vec(0.2), w_prev = d.vec(3.0);
  const double dt = 0.01, dt_prev = 0.01;
  const Quat back = quat_from_rotvec(-w_prev * dt_prev);
  const auto exact = [&](const Vec4& y) -> Vec3 {
    const Mat3 c = thesis_dcm(y);
    const Mat3 c_prev = thesis_dcm(wxyz(quat_from_wxyz(y) * back));
    return dt * c * a - dt_prev * c_prev * a_prev;
  };
  const Mat34 numeric = numerical_jacobian<3, 4>(exact, q);
  const Mat34 analytic = ModifiedEkf::velocity_attitude_jacobian(q, a, dt, a_prev, w_prev, dt_prev);
  const Mat34 printed_sign = dcm_times_vector_jacobian(
      q, dt * a - dt_prev * a_prev - dt_prev * dt_prev * w_prev.cross(a_prev));
  const double corrected_error = (analytic - numeric).cwiseAbs().maxCoeff();
  const double printed_error = (printed_sign - numeric).cwiseAbs().maxCoeff();
  EXPECT_LT(corrected_error, 0.1 * printed_error);
  EXPECT_GT(printed_error, 1e-4);
}

TEST(ThesisMechanization, StrapdownFormEqualsTheTipNavigatorAndSurvivesRebuilds) {
  // Continuing, the kStrapdown mechanization is core/nav's TipNavigator; rebuilt at every step from a state
  // moved by 1 µm (as after an update), its velocity increments are unchanged: the coning/sculling history
  // and the lever-arm rate survive the rebuild.
  const auto trajectory = std::shared_ptr<const sim::Trajectory>(sim::make_trajectory("hand-3d", sim::TrajectoryOptions{}));
  const sim::ImuSynthesizer synthesizer(trajectory, sim::SynthesisConfig{});
  const KinematicState tip0 = synthesizer.tip_truth(0.0);
  const Vec3 lever = synthesizer.config().tip_offset_b;
  nav::TipNavigator navigator = nav::TipNavigator::from_tip(0, tip0.position, tip0.velocity, tip0.q_nb, lever, tip0.omega_b);
  ThesisMechanization continuing(ThesisPropagation::kStrapdown, lever, nav::StrapdownOptions{});
  ThesisMechanization rebuilt(ThesisPropagation::kStrapdown, lever, nav::StrapdownOptions{});
  continuing.reset(tip0.omega_b);
  rebuilt.reset(tip0.omega_b);
  TipKinematicState a{0, tip0.position, tip0.velocity, tip0.q_nb}, b = a;
  double max_position = 0.0, max_velocity_increment = 0.0;
  for (std::int64_t k = 1; k <= 300; ++k) {
    const ImuIncrement inc = synthesizer.increment(k);
    navigator.update(inc);
    const ThesisMechanizationStep sa = continuing.step(a, inc);
    a = TipKinematicState{inc.t_ns, a.position_n + sa.delta_position_n, a.velocity_n + sa.delta_velocity_n, sa.q_end};
    b.position_n += Vec3(1e-6, 0.0, 0.0);
    const ThesisMechanizationStep sb = rebuilt.step(b, inc);
    b = TipKinematicState{inc.t_ns, b.position_n + sb.delta_position_n, b.velocity_n + sb.delta_velocity_n, sb.q_end};
    max_position = std::max(max_position, (a.position_n - navigator.tip().position).norm());
    max_velocity_increment = std::max(max_velocity_increment, (sa.delta_velocity_n - sb.delta_velocity_n).norm());
  }
  EXPECT_LT(max_position, 1e-12);
  EXPECT_LT(max_velocity_increment, 1e-12);
  EXPECT_LT((a.q_nb.coeffs() - navigator.imu_state().q_nb.coeffs()).norm(), 1e-14);
}

TEST(ThesisMechanization, PrefilterOptionIsAppliedBeforeEitherFormAndDropsGravity) {
  // Thesis §2.2.8 band-pass on: g_n is not added (the high-pass removes the gravity reaction); a tool at
  // rest, whose accelerometers read −g, then stays put in both forms (the filter starts from zero input).
  nav::StrapdownOptions options;
  options.prefilter.enabled = true;
  for (const ThesisPropagation form : {ThesisPropagation::kFirstOrder, ThesisPropagation::kStrapdown}) {
    ThesisMechanization mech(form, Vec3(0.0, 0.0, 0.15), options);
    mech.reset(Vec3::Zero());
    EXPECT_EQ(mech.gravity_n(), Vec3::Zero());
    TipKinematicState state;
    for (int k = 1; k <= 500; ++k) {
      const ImuIncrement rest{k * 10'000'000LL, 0.01, Vec3::Zero(), Vec3(0.0, 0.0, -kStandardGravity * 0.01), 25.0};
      const ThesisMechanizationStep& step = mech.step(state, rest);
      state = TipKinematicState{rest.t_ns, state.position_n + step.delta_position_n,
                                state.velocity_n + step.delta_velocity_n, step.q_end};
    }
    // The high-pass' step response decays (0.5 Hz): what is left is its transient, integrated.
    EXPECT_LT(state.velocity_n.norm(), 0.05) << static_cast<int>(form);
    EXPECT_TRUE(state.position_n.allFinite());
  }
}

}  // namespace
}  // namespace tiptrack::fusion
