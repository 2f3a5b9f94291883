#pragma once
// TipTrack's error-state EKF: the strapdown mechanization of core/nav (TipNavigator, unchanged) as
// the nominal state, a 15-state error state (δp, δv, φ, δb_g, δb_a) with optional blocks (scale factors,
// camera–IMU time offset, tip lever arm), updated with triangulated tip positions and shaft directions.
// Model and derivations: eskf_model.hpp; state and layout: eskf_state.hpp; covariance kernels:
// eskf_covariance.hpp; options: eskf_options.hpp.
//
// Delayed camera measurements: state history plus replay (chosen over a delayed horizon with an output
// predictor because the output then is the filter itself at the newest epoch, covariance included, which
// the integrity monitor needs at every sample, and because an on-time measurement costs nothing extra).
//  - After each propagation a snapshot (nominal state and P, before any update at that epoch) is stored in a
//    ring of kEskfHistoryEpochs epochs (every snapshot_stride-th epoch), and the filter's input increment in
//    a ring of the same depth.
//  - A measurement is assigned to the epoch nearest to its IMU-clock time t_m + t̂_d and logged (a ring of
//    kEskfMeasurementLog entries). If that epoch is the newest one it is applied at once. Otherwise the
//    filter restores the latest snapshot at or before that epoch and replays: at each epoch it applies the
//    logged measurements of that epoch in arrival order, then propagates the stored increment to the next
//    epoch (with the biases as now estimated) and rewrites its snapshot. A late measurement therefore
//    gives the same estimate as the same measurement delivered on time (to rounding), and measurements
//    from several sources may arrive out of order.
//  - A measurement older than the history is not used (UpdateOutcome::kIgnored, counted in diagnostics());
//    nor one whose replay would have to start at or before the epoch of a measurement already dropped from
//    the log (possible only above ≈ 50 measurements per second with long delays), nor one later than the
//    newest epoch by more than max_extrapolation_s.
//  The nominal navigator is rebuilt from a snapshot (or after an injection) from its NavState and the stored
//  increments (TipNavigator::prime), so its multi-sample coning/sculling history survives corrections.
// Updates: Joseph form, symmetrisation, χ² gate on the NIS (gate_probability), then injection and reset.
//
// Re-initialization. Every tip fix's NIS (accepted or gated) goes to a ConsistencyMonitor (a window of N fixes
// against χ²_{3N}, and a run of gated fixes; thresholds and why: consistency_monitor.hpp). When it trips, the
// solution no longer describes what vision sees: a bad start (a wrong IMU calibration, a wrong initial state),
// a velocity error taken from fixes that all agreed with it, or a coast that went further than the covariance
// says. Such a filter gates out every later fix and never re-acquires, so it is re-initialized from vision, at
// the epoch E of the fix that tripped the test:
//  - position: that fix, referred to E (p = p_fix − v Δ, Δ = t_fix + t̂_d − t_E, |Δ| ≤ h/2);
//  - velocity: the chord of the two latest fixes within max_fix_span_s, (p₂ − p₁)/(t₂ − t₁), the velocity at
//    the middle of their interval: σ_v = √(σ₁² + σ₂²)/Δt + a_allow·Δt/2 (a_allow: the motion's acceleration);
//    without such a pair the filter's own velocity with σ = velocity_sigma_m_s;
//  - attitude: its own where still consistent with the latest shaft direction d (within max_shaft_age_s),
//    compared at the shaft's own epoch S (a frame set's shaft arrives after its tip, so d is usually one frame
//    older than the fix, when a hand turning at 2 rad/s is 0.1 rad away): the angle between Ĉ_S u and d inside
//    the χ²₂ gate of σ_d² + σ₀² (σ₀ the initial attitude σ); otherwise rebuilt at S, then carried to E by the
//    gyro's rotation over S..E:
//    the smallest rotation that takes Ĉu onto d (the tool axis from vision, exact to σ_d), then the rotation
//    about d that brings the mean specific force of the last gravity_window_s (gyro-rotated into the body axes
//    of E) closest to −g in the plane normal to d (skipped within 17° of vertical, where gravity cannot see
//    it); its σ about d is about_shaft_sigma_rad (the hand's mean acceleration tilts gravity's direction);
//  - biases, scale factors, time offset and lever arm: the current estimates are kept (what the fixes taught
//    survives); the biases' σ is that of an uncalibrated unit (EskfReinitialization::*_bias_sigma: a repeated
//    inconsistency is most often the calibration), the others' their initial σ; and from then on until the
//    next reset() the biases drift as an uncalibrated unit's would (EskfReinitialization::*_bias_drift): a
//    filter that has found itself inconsistent no longer trusts the calibration; for the same reason it then
//    estimates the scale factors too (EskfReinitialization::estimate_scale_factors: the layout grows to the
//    scale blocks, which is possible here because the covariance and the history start afresh);
//  - covariance: the reset's construction with the initial σ of TipInitialState (position σ at least the fix's),
//    the velocity and attitude σ above where larger;
//  then the stored increments propagate the new state to the newest epoch. History before E is discarded (its
//  snapshots and logged measurements belong to the rejected solution): a measurement older than E is ignored.
//  The consistency alarm (TipEstimate::consistency_alarm) is raised at that call and held until a full window
//  of fixes after the re-initialization has passed the window test.
// No allocation per sample: fixed-size Eigen types and rings allocated at construction.
#include "tiptrack/fusion/consistency_monitor.hpp"
#include "tiptrack/fusion/eskf_model.hpp"
#include "tiptrack/fusion/eskf_options.hpp"
#include "tiptrack/fusion/eskf_state.hpp"
#include "tiptrack/fusion/tip_filter.hpp"
#include "tiptrack/nav/tip_navigator.hpp"

#include <array>
#include <cstdint>
#include <vector>

namespace tiptrack::fusion {

/// Epochs of history kept for delayed measurements (1.28 s at 100 Hz).
inline constexpr int kEskfHistoryEpochs = 128;
/// Measurements remembered for replay.
inline constexpr int kEskfMeasurementLog = 64;

struct EskfDiagnostics {
  std::int64_t propagations = 0;        ///< epochs propagated since reset (replays not counted)
  std::int64_t replayed_epochs = 0;     ///< epochs re-propagated for delayed measurements
  std::int64_t stale_measurements = 0;  ///< older than the history: not used
  std::int64_t future_measurements = 0; ///< too far after the newest epoch: not used
  std::int64_t accepted = 0, rejected_by_gate = 0;
  std::int64_t saturated_epochs = 0;    ///< epochs with a clipped gyro or accelerometer axis
  std::int64_t reinitializations = 0;   ///< re-initializations from vision (consistency test failed)
  std::int64_t rebuilt_attitudes = 0;   ///< of those, the ones whose attitude came from the shaft and gravity
};

class Eskf final : public TipFilter {
 public:
  /// Throws std::invalid_argument for invalid options (negative noise, prefilter on, stride < 1, …).
  explicit Eskf(const EskfOptions& options);

  const char* name() const override { return "eskf"; }
  /// Start (or re-zero in the holder): nominal from the initial state, P from its sigmas and the options.
  void reset(const TipInitialState& initial) override;
  void propagate(const ImuIncrement& increment) override;
  UpdateOutcome update_tip_position(const TipPositionMeasurement& measurement) override;
  UpdateOutcome update_shaft_direction(const ShaftDirectionMeasurement& measurement) override;
  TipEstimate estimate() const override;
  double last_nis() const override { return last_nis_; }
  int last_nis_dof() const override { return last_nis_dof_; }

  const EskfNominal& nominal() const { return nominal_; }
  const EskfLayout& layout() const { return layout_; }
  const EskfOptions& options() const { return options_; }
  /// The 25×25 storage; the top-left layout().dimension square is the error covariance.
  const EskfMatrix& covariance() const { return covariance_; }
  Mat3 tip_position_covariance() const;
  Mat3 attitude_covariance() const;
  /// Φ of the last propagation (for the smoother), identity beyond n.
  EskfMatrix last_transition() const { return dense_transition(last_transition_, layout_); }
  const EskfDiagnostics& diagnostics() const { return diagnostics_; }
  /// Epochs since reset (the index of the newest epoch; 0 right after reset).
  std::int64_t epoch() const { return newest_epoch_; }
  /// Raised at a re-initialization, held until a window of consistent fixes has followed it.
  bool consistency_alarm() const { return consistency_alarm_; }
  const ConsistencyMonitor& consistency() const { return consistency_; }

 private:
  enum class MeasurementKind : std::uint8_t { kTipPosition, kShaftDirection };
  struct LoggedMeasurement {
    MeasurementKind kind = MeasurementKind::kTipPosition;
    std::int64_t epoch = -1;
    std::int64_t t_ns = 0;
    Vec3 value = Vec3::Zero();
    Mat3 covariance = Mat3::Identity();
    UpdateOutcome outcome = UpdateOutcome::kIgnored;
    double nis = 0.0;
  };
  struct Snapshot {
    std::int64_t epoch = -1;
    EskfNominal nominal;
    EskfMatrix covariance;
  };

  struct RecentFix {
    std::int64_t t_ns = 0;
    Vec3 position = Vec3::Zero();
    double variance = 0.0;  // λ_max of the fix's covariance
  };

  UpdateOutcome handle(const LoggedMeasurement& measurement);
  void remember(const LoggedMeasurement& measurement);
  void reinitialize(const LoggedMeasurement& fix);
  /// The attitude for a re-initialization and its covariance (see the top).
  Quat reinitialized_attitude(const LoggedMeasurement& fix, Mat3* attitude_covariance);
  /// P from the reset's σ (tip coordinates) mapped to the IMU point at the current nominal state.
  void set_initial_covariance(double position_sigma, double velocity_sigma, const Mat3& attitude_covariance,
                              double gyro_bias_sigma, double accel_bias_sigma, double gyro_scale_sigma,
                              double accel_scale_sigma);
  void advance(const ImuIncrement& increment, bool count);  // mechanization + covariance, no snapshot
  ImuIncrement corrected(const ImuIncrement& increment) const;
  void rebuild_navigator();
  void store_snapshot();
  void restore_snapshot(const Snapshot& snapshot);
  void apply(LoggedMeasurement& measurement);
  void apply_logged_at(std::int64_t epoch, std::int64_t skip_index);
  std::int64_t nearest_epoch(double imu_time_s) const;
  double epoch_time_s(std::int64_t epoch) const;
  const ImuIncrement& increment_at(std::int64_t epoch) const;

  EskfOptions options_;
  EskfLayout layout_;
  EskfNoise noise_;  // options_.noise, the bias drift raised after a re-initialization (EskfReinitialization)
  double gate_threshold_[4] = {0.0, 0.0, 0.0, 0.0};  // χ² quantile by dof (index = dof)
  nav::TipNavigator navigator_;
  EskfNominal nominal_;
  EskfMatrix covariance_;
  EskfTransition last_transition_;
  EskfDiagnostics diagnostics_;
  std::int64_t newest_epoch_ = 0;
  std::int64_t t0_ns_ = 0;
  int steps_since_symmetrize_ = 0;
  bool initialized_ = false;
  double last_nis_;
  int last_nis_dof_ = 0;
  double previous_temperature_c_ = 0.0;
  bool have_previous_temperature_ = false;
  TipInitialState initial_;                 // σ of the last reset, for re-initializations
  ConsistencyMonitor consistency_;
  bool consistency_alarm_ = false;
  std::array<RecentFix, 2> recent_fixes_{};  // the two latest tip fixes in time, [1] newest
  int recent_fix_count_ = 0;
  bool have_shaft_ = false;
  LoggedMeasurement latest_shaft_;

  std::vector<ImuIncrement> increments_;  // ring, index epoch % size (epoch ≥ 1)
  std::vector<std::int64_t> epoch_t_ns_;  // ring, time of each epoch (epoch ≥ 0)
  std::vector<Snapshot> snapshots_;       // ring, index (epoch / stride) % size
  std::vector<LoggedMeasurement> log_;    // ring, index sequence % size
  std::int64_t log_count_ = 0;            // measurements ever logged since reset
  std::int64_t evicted_epoch_ = -1;       // latest epoch of a measurement dropped from the log
};

}  // namespace tiptrack::fusion
