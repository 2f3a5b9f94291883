#pragma once
// The mean propagation of the thesis' filters (§4.1 "x̃_{k+1} = f(x̃_k)", §4.2 eq. 4.12): one step of the
// tool-tip SDINS of eq. 2.50 from a given tip state, in one of two forms.
//
//  kFirstOrder — thesis eq. 4.12 literally, over the IMU interval (t_k, t_k+1], T = dt:
//      r_{k+1} = r_k + T v_k
//      v_{k+1} = v_k + T (C_k a_k + g_n),  a_k = f − a_t − a_n = f + ω̇ × r + ω × (ω × r)   (eq. 2.23, 2.28)
//      q_{k+1} = (I + ½ T Λ(ω)) q_k, then normalized (the thesis does not say; without it |q| drifts)
//    with the IMU's interval means ω = Δθ/T, f = Δv/T and ω̇ from the two latest increments
//    (nav::rate_derivative; zero at the first step).
//  kStrapdown — the same equations integrated exactly over the interval: the project's tip navigator
//    (core/nav TipNavigator: multi-sample coning/sculling, exact interval form of eq. 2.23). This is the
//    thesis' "SDINS of chapter 2" (§4.3: errors "compensated according to chapter 2") done without the
//    first-order truncation; the first-order form leaves ½ a T t of position error after t seconds of
//    acceleration a (0.9 mm after one 16 fps frame interval at 3 m/s²).
//
// Both give, per step, the tip increments (Δr, Δv over the step), the attitude, and the two quantities the
// Jacobians need: the mean tip specific force a in body axes at the start attitude, defined by
// Δv = T (C_k a + g_n) (for kFirstOrder exactly the a_k above), and the rate ω = φ/T of the step's rotation
// vector (for Λ).
//
// The filter owns the state; step() starts from whatever state the filter passes (after a Kalman update it
// differs from where the previous step ended). In kStrapdown form the navigator is then rebuilt from that
// state and primed with the stored increments, so the coning/sculling history survives updates; when the
// state is exactly the previous step's end, the navigator simply continues. The thesis' band-pass
// pre-filter (StrapdownOptions::prefilter) is applied here, before either form, so that it too survives
// the rebuilds; g_n is then dropped as Strapdown does (see nav/prefilter.hpp).
#include "tiptrack/common/types.hpp"
#include "tiptrack/nav/prefilter.hpp"
#include "tiptrack/nav/strapdown.hpp"
#include "tiptrack/nav/tip_kinematics.hpp"
#include "tiptrack/nav/tip_navigator.hpp"

#include <array>
#include <optional>

namespace tiptrack::fusion {

enum class ThesisPropagation {
  kFirstOrder,  ///< eq. 4.12 as printed
  kStrapdown,   ///< eq. 2.50 integrated exactly by core/nav's TipNavigator
};

/// Tool-tip state the mechanization starts a step from.
struct TipKinematicState {
  std::int64_t t_ns = 0;
  Vec3 position_n = Vec3::Zero();
  Vec3 velocity_n = Vec3::Zero();
  Quat q_nb = Quat::Identity();
};

struct ThesisMechanizationStep {
  double dt = 0.0;
  Vec3 delta_position_n = Vec3::Zero();  ///< r_{k+1} − r_k
  Vec3 delta_velocity_n = Vec3::Zero();  ///< v_{k+1} − v_k (gravity included)
  Quat q_start = Quat::Identity();       ///< q_k
  Quat q_end = Quat::Identity();         ///< q_{k+1}
  Vec3 tip_specific_force_b = Vec3::Zero();  ///< a with Δv = T (C_k a + g_n)
  Vec3 omega_b = Vec3::Zero();               ///< rotation vector of the step / T
  Vec3 end_omega_b = Vec3::Zero();           ///< body rate estimate at t_{k+1} (lever-arm velocity)
};

class ThesisMechanization {
 public:
  ThesisMechanization(ThesisPropagation propagation, const Vec3& lever_arm_b,
                      const nav::StrapdownOptions& strapdown_options);

  /// Forget the increment history; ω at the start (for the lever-arm velocity of kStrapdown).
  void reset(const Vec3& initial_omega_b);

  /// One step from `start` over `increment` (throws std::invalid_argument if dt ≤ 0).
  const ThesisMechanizationStep& step(const TipKinematicState& start, const ImuIncrement& increment);

  const ThesisMechanizationStep& last_step() const { return step_; }
  /// g_n as the mechanization adds it (zero with the pre-filter on).
  const Vec3& gravity_n() const { return gravity_n_; }
  ThesisPropagation propagation() const { return propagation_; }
  const Vec3& lever_arm_b() const { return lever_arm_b_; }

 private:
  void push_history(const ImuIncrement& increment);
  void rebuild_navigator(const TipKinematicState& start);

  ThesisPropagation propagation_;
  Vec3 lever_arm_b_;
  nav::StrapdownOptions strapdown_options_;  // prefilter off (applied here), gravity as configured
  Vec3 gravity_n_;
  std::optional<nav::BandPassPrefilter> prefilter_;
  bool prefilter_enabled_ = false;
  nav::PrefilterOptions prefilter_options_;
  // Conditioned increments before the current one, [0] = newest, history_count_ valid.
  std::array<ImuIncrement, nav::kMaxPreviousIntervals> history_{};
  int history_count_ = 0;
  Vec3 omega_b_ = Vec3::Zero();  // rate at the end of the last step
  std::optional<nav::TipNavigator> navigator_;
  ThesisMechanizationStep step_;
};

}  // namespace tiptrack::fusion
