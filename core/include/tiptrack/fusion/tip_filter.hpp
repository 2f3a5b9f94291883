#pragma once
// The interface every tool-tip estimator implements (thesis EKFs of §4.1–4.3, the modified EKF of §4.2,
// TipTrack's error-state EKF, and the vision-only / SDINS-only references), so that the simulated trial, the
// benchmark and the station run any of them the same way:
//   reset(initial) → { propagate(IMU increment) … update_*(camera measurement) … } → estimate() after each call.
// Frames and units: navigation frame NED (as core/nav), SI, q_nb body → navigation, time stamps int64 ns on the
// run's clock. A camera measurement may be older than the last IMU increment (camera latency); a filter either
// handles the delay (history and replay, or a delayed horizon) or documents that it applies the measurement at
// the current time.
#include "tiptrack/common/types.hpp"

#include <limits>

namespace tiptrack::fusion {

/// A triangulated tool-tip position in the navigation frame, with its covariance (from the pixel noise).
struct TipPositionMeasurement {
  std::int64_t t_ns = 0;  ///< exposure mid-time of the frame set
  Vec3 position_n = Vec3::Zero();
  Mat3 covariance = Mat3::Identity() * 1e-8;  ///< m²
};

/// The tool axis seen by vision: unit vector from the tip to the shaft marker, navigation frame, with a
/// covariance of rank 2 (perpendicular to the direction).
struct ShaftDirectionMeasurement {
  std::int64_t t_ns = 0;
  Vec3 direction_n = Vec3::UnitZ();
  Mat3 covariance = Mat3::Identity() * 1e-6;  ///< (unit vector)², rank 2
};

/// Where a filter starts (the reference holder, thesis §1.3, or a known state in simulation) and how sure it is.
struct TipInitialState {
  std::int64_t t_ns = 0;
  Vec3 tip_position_n = Vec3::Zero();
  Vec3 tip_velocity_n = Vec3::Zero();
  Quat q_nb = Quat::Identity();
  Vec3 omega_b = Vec3::Zero();  ///< body rate at t_ns (zero at rest)
  double position_sigma_m = 0.5e-3;
  double velocity_sigma_m_s = 1e-3;
  double attitude_sigma_rad = 0.01;
};

struct TipEstimate {
  std::int64_t t_ns = 0;
  Vec3 tip_position_n = Vec3::Constant(std::numeric_limits<double>::quiet_NaN());
  Vec3 tip_velocity_n = Vec3::Constant(std::numeric_limits<double>::quiet_NaN());
  Quat q_nb = Quat::Identity();
  /// 3×3 covariance of the tip position (m²) and of the attitude error as a small rotation vector (rad²).
  /// NaN where a method does not provide one (vision-only without a model, SDINS-only).
  Mat3 tip_position_covariance = Mat3::Constant(std::numeric_limits<double>::quiet_NaN());
  Mat3 attitude_covariance = Mat3::Constant(std::numeric_limits<double>::quiet_NaN());
  bool valid = false;  ///< false until the estimator has an estimate (vision-only before its first fix)
  /// The estimator's own test found it inconsistent with its measurements (the ESKF: consistency_monitor.hpp)
  /// and it has not yet shown a full window of consistent fixes since it re-initialized. The integrity monitor
  /// raises its alarm on it whatever the covariance says. Estimators without such a test leave it false.
  bool consistency_alarm = false;
};

enum class UpdateOutcome {
  kAccepted,        ///< applied
  kRejectedByGate,  ///< χ² gate: treated as an outlier
  kIgnored,         ///< this estimator does not use this kind of measurement
};

class TipFilter {
 public:
  virtual ~TipFilter() = default;
  /// Short name as the CLI spells it: continuous, switch, modified, eskf, vision-only, sdins-only.
  virtual const char* name() const = 0;
  virtual void reset(const TipInitialState& initial) = 0;
  virtual void propagate(const ImuIncrement& increment) = 0;
  virtual UpdateOutcome update_tip_position(const TipPositionMeasurement& measurement) = 0;
  virtual UpdateOutcome update_shaft_direction(const ShaftDirectionMeasurement&) { return UpdateOutcome::kIgnored; }
  /// The current output (at the last increment's time).
  virtual TipEstimate estimate() const = 0;
  /// Normalized innovation squared of the last accepted or gated update (NaN if none or not defined).
  virtual double last_nis() const { return std::numeric_limits<double>::quiet_NaN(); }
  /// Degrees of freedom of that innovation.
  virtual int last_nis_dof() const { return 0; }
};

}  // namespace tiptrack::fusion
