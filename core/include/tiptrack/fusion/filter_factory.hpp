#pragma once
// Building tool-tip estimators by the names the CLI uses, from one settings struct whose noise comes from
// the IMU model (imu::ImuErrorModel::noise_densities()).
//
// Built in, in this order: continuous, switch (thesis §4.1/4.3, ThesisEkf), modified (§4.2, ModifiedEkf),
// vision-only, sdins-only, eskf (TipTrack's error-state EKF, eskf.hpp; eskf_options() below) — the six names
// of `tiptrack sim-trial --filter`, all made here (eskf last, where the bindings used to append it). Further estimators can be added with add():
//   TipFilterFactory factory;
//   factory.add("my-filter", [](const TipFilterSettings& s) { return make_my_filter(/* from s */); });
//   auto filter = factory.make("my-filter", settings);
//
// The thesis' input noise η (eq. 4.2) is white and its model has no bias states; thesis_noise_from_imu()
// folds the IMU's bias into the white densities so that the filter does not trust the SDINS beyond what the
// bias allows: an unmodelled constant bias b makes a velocity (attitude) error b·t, variance σ_b² t², which a
// white density q matches at t = h (q h = σ_b² h²), hence q_eff = N² + σ_b² h for a horizon h of the order
// of the longest stretch the filter bridges (ThesisNoiseInflation::bias_horizon_s).
#include "tiptrack/fusion/eskf_options.hpp"
#include "tiptrack/fusion/modified_ekf.hpp"
#include "tiptrack/fusion/sdins_only.hpp"
#include "tiptrack/fusion/thesis_ekf.hpp"
#include "tiptrack/fusion/tip_filter.hpp"
#include "tiptrack/fusion/vision_only.hpp"
#include "tiptrack/imu/imu_error_model.hpp"

#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace tiptrack::fusion {

struct ThesisNoiseInflation {
  double bias_horizon_s = 1.0;          ///< h above; 0 = white noise alone
  double extra_gyro_bias_sigma = 0.0;   ///< rad/s, e.g. an uncalibrated unit's turn-on bias
  double extra_accel_bias_sigma = 0.0;  ///< m/s²
};

/// η densities for the thesis' filters: √(N² + (σ_b² + σ_extra²) h) per triad. Throws std::invalid_argument
/// if a white-noise density is not positive (imu_noise not set) or an inflation field is negative.
ThesisNoise thesis_noise_from_imu(const imu::ImuNoiseDensities& imu_noise, const ThesisNoiseInflation& inflation = {});

struct TipFilterSettings {
  // Every filter.
  Vec3 lever_arm_b = nav::default_lever_arm();  ///< tip relative to the IMU origin, body axes
  nav::StrapdownOptions strapdown;
  imu::ImuNoiseDensities imu_noise;  ///< from ImuErrorModel::noise_densities(); must be set for the EKFs
  /// Sensor ranges (ImuSpec gyro/accel range; 0 = unknown), for estimators that check saturation (the
  /// ESKF); the thesis' filters do not use them.
  double gyro_range_rad_s = 0.0;
  double accel_range_m_s2 = 0.0;
  /// The IMU's spec, if known: the ESKF then bounds its GM bias bank (EskfOptions::from_imu(noise, spec)) and
  /// takes the ranges from it where the two fields above are 0.
  std::shared_ptr<const imu::ImuSpec> imu_spec;
  // eskf (EskfOptions::from_imu; lever arm, mechanization and ranges from the fields above).
  double eskf_bias_drift_inflation = 1.0;  ///< multiplies the bias drift densities
  double eskf_gate_probability = 0.9999;   ///< χ² gate of the ESKF's updates
  // continuous, switch, modified (ThesisFilterOptions; noise = thesis_noise_from_imu(imu_noise, inflation)).
  ThesisNoiseInflation thesis_noise_inflation;
  ThesisPropagation thesis_propagation = ThesisPropagation::kStrapdown;
  VisionVelocityOptions vision_velocity;
  bool align_measurement_time = true;
  double gate_nis_threshold = 0.0;
  ContinuousNoise continuous_noise = ContinuousNoise::kContinuousTime;  ///< continuous
  double continuous_hold_limit_s = 0.25;           ///< continuous (kFrameNoise)
  double modified_measurement_noise_factor = 2.0;  ///< modified, eq. 4.27
  double modified_velocity_noise_factor = 2.0;     ///< modified, Δv input noise
  VisionOnlyOptions vision_only;                   ///< vision-only
};

ThesisFilterOptions thesis_filter_options(const TipFilterSettings& settings);
ThesisEkfOptions thesis_ekf_options(const TipFilterSettings& settings, ThesisEkfMode mode);
ModifiedEkfOptions modified_ekf_options(const TipFilterSettings& settings);
SdinsOnlyOptions sdins_only_options(const TipFilterSettings& settings);
/// The ESKF's options: EskfOptions::from_imu(imu_noise[, *imu_spec]), then lever arm, mechanization, ranges,
/// drift inflation and gate from the settings. Throws std::invalid_argument if imu_noise is not set.
EskfOptions eskf_options(const TipFilterSettings& settings);

using TipFilterMaker = std::function<std::unique_ptr<TipFilter>(const TipFilterSettings&)>;

class TipFilterFactory {
 public:
  /// With the built-in filters.
  TipFilterFactory();
  /// Register (or replace) a maker under `name`. Throws std::invalid_argument for an empty name or maker.
  void add(const std::string& name, TipFilterMaker maker);
  bool has(const std::string& name) const;
  /// In registration order (built-ins first).
  std::vector<std::string> names() const;
  /// Throws std::invalid_argument for an unknown name (listing the valid ones) or invalid settings.
  std::unique_ptr<TipFilter> make(const std::string& name, const TipFilterSettings& settings) const;

 private:
  std::vector<std::pair<std::string, TipFilterMaker>> makers_;
};

/// The built-in names: continuous, switch, modified, vision-only, sdins-only, eskf.
const std::vector<std::string>& builtin_tip_filter_names();

/// A built-in filter by name (TipFilterFactory{}.make(name, settings)).
std::unique_ptr<TipFilter> make_tip_filter(const std::string& name, const TipFilterSettings& settings);

}  // namespace tiptrack::fusion
