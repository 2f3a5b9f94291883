#pragma once
// TipTrack's error-state EKF (issue 4): the strapdown mechanization of core/nav (TipNavigator, unchanged) as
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
// No allocation per sample: fixed-size Eigen types and rings allocated at construction.
#include "tiptrack/fusion/eskf_model.hpp"
#include "tiptrack/fusion/eskf_options.hpp"
#include "tiptrack/fusion/eskf_state.hpp"
#include "tiptrack/fusion/tip_filter.hpp"
#include "tiptrack/nav/tip_navigator.hpp"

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

  UpdateOutcome handle(const LoggedMeasurement& measurement);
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

  std::vector<ImuIncrement> increments_;  // ring, index epoch % size (epoch ≥ 1)
  std::vector<std::int64_t> epoch_t_ns_;  // ring, time of each epoch (epoch ≥ 0)
  std::vector<Snapshot> snapshots_;       // ring, index (epoch / stride) % size
  std::vector<LoggedMeasurement> log_;    // ring, index sequence % size
  std::int64_t log_count_ = 0;            // measurements ever logged since reset
  std::int64_t evicted_epoch_ = -1;       // latest epoch of a measurement dropped from the log
};

}  // namespace tiptrack::fusion
