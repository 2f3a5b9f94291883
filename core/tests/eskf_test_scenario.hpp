#pragma once
// Short synthesized runs for the ESKF tests: a core/sim trajectory placed in the thesis rig's workspace,
// exact increments with the 3DM-GX1 error model on top, and tip measurements made from the truth plus noise
// drawn from the covariance that N-view triangulation on the thesis rig reports at that point (four cameras,
// pixel noise sigma_px). The full render/detect pipeline is tested elsewhere; here the measurement noise is
// exactly what the filter is told, so that consistency can be checked against the χ² distribution.
//
// The IMU model: white noise and bias drift (GM bank + RRW) always; deterministic and thermal errors as
// requested (and corrected with the same model, a calibrated unit, when `calibrated`); the sensor bandwidth
// filter off (a 30 Hz low-pass delays the 17 Hz tremor by ≈ 7 ms, an unmodelled error the ESKF does not
// claim to absorb); quantization on; saturation on only when asked (`saturation`): the default hand-3d
// motion reaches 345 °/s, beyond the 3DM-GX1's ±300 °/s, and a clipped rate is an error no model noise covers
// (EskfOptions::gyro_range flags it, test_eskf_integrity).
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/fusion/eskf.hpp"
#include "tiptrack/imu/imu_error_model.hpp"
#include "tiptrack/imu/imu_spec.hpp"
#include "tiptrack/sim/imu_synthesizer.hpp"
#include "tiptrack/sim/trajectory.hpp"
#include "tiptrack/vision/thesis_rig.hpp"
#include "tiptrack/vision/triangulation.hpp"

#include <cmath>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

namespace tiptrack::fusion::testing {

inline std::string spec_path(const std::string& name) {
  return std::string(TIPTRACK_DATA_DIR) + "/imu_specs/" + name + ".yaml";
}

struct ScenarioConfig {
  std::string trajectory = "hand-3d";
  double duration_s = 10.0;
  double imu_rate_hz = 100.0;
  double camera_fps = 20.0;
  double camera_phase_s = 0.0037;  ///< frame times k/fps + phase (off the IMU grid on purpose)
  double sigma_px = 0.05;  ///< sub-pixel centroid noise (the tip σ is then ≈ 0.1–0.15 mm)
  std::uint64_t seed = 1;
  bool deterministic_errors = false;  ///< draw the unit's deterministic errors
  bool calibrated = true;             ///< correct them with the model (only with deterministic_errors)
  Vec3 extra_gyro_bias = Vec3::Zero();   ///< a constant added to every gyro sample (uncalibrated turn-on)
  Vec3 extra_accel_bias = Vec3::Zero();
  double camera_time_offset_s = 0.0;  ///< frames are stamped t − offset (camera clock behind)
  Vec3 lever_arm_b = Vec3(0.0, 0.0, 0.15);  ///< the true lever arm
  std::vector<std::pair<double, double>> outages;  ///< no frames in [a, b) s
  bool shaft = false;                 ///< also a shaft-direction measurement per frame
  bool saturation = false;            ///< the sensor's ±range clipping
  double gyro_range_rad_s = 0.0;      ///< 0: the spec's ±range; else this one (to make a trajectory clip)
  double shaft_sigma_rad = 2e-3;
  double initial_position_sigma_m = 0.3e-3;
  double initial_velocity_sigma_m_s = 1e-3;
  double initial_attitude_sigma_rad = 2e-3;
};

struct Scenario {
  ScenarioConfig config;
  std::vector<ImuIncrement> exact;         ///< epoch k = 1..N at index k−1
  std::vector<ImuIncrement> measured;      ///< what the IMU reports (before calibration)
  std::vector<KinematicState> imu_truth;   ///< epochs 0..N
  std::vector<Vec3> gyro_bias, accel_bias; ///< true additive biases, epochs 1..N at index k−1
  std::vector<TipPositionMeasurement> tips;
  std::vector<ShaftDirectionMeasurement> shafts;
  std::vector<Vec3> tip_truth_at_frames;
  TipInitialState initial;                 ///< truth at t = 0 plus an error drawn from its sigmas
  std::shared_ptr<imu::ImuErrorModel> model;
  EskfOptions options;                     ///< from the model's noise densities, lever arm nominal
  Vec3 tip_truth(std::size_t epoch) const {
    return imu_truth[epoch].position + imu_truth[epoch].q_nb * config.lever_arm_b;
  }
};

inline Scenario make_scenario(const ScenarioConfig& config) {
  Scenario s;
  s.config = config;
  const CameraRig rig = thesis_rig();
  sim::TrajectoryOptions trajectory_options;
  trajectory_options.duration_s = config.duration_s + 1.0;
  trajectory_options.seed = config.seed;
  trajectory_options.tip_offset_b = config.lever_arm_b;
  trajectory_options.origin_n = rig.T_nav_world() * thesis_workspace_centre();
  const auto trajectory =
      std::shared_ptr<const sim::Trajectory>(sim::make_trajectory(config.trajectory, trajectory_options));
  sim::SynthesisConfig synthesis;
  synthesis.rate_hz = config.imu_rate_hz;
  synthesis.tip_offset_b = config.lever_arm_b;
  const sim::ImuSynthesizer synthesizer(trajectory, synthesis);

  imu::ImuSpec spec = imu::load_imu_spec(spec_path("3dm-gx1"));
  if (config.gyro_range_rad_s > 0.0) spec.gyro.range = config.gyro_range_rad_s;
  imu::ErrorSwitches switches;
  switches.bandwidth = false;
  switches.thermal = false;
  switches.saturation = config.saturation;
  switches.deterministic = config.deterministic_errors;
  const imu::ImuParameters parameters =
      config.deterministic_errors ? imu::draw_imu_parameters(spec, config.seed + 100) : imu::ImuParameters::ideal();
  s.model = std::make_shared<imu::ImuErrorModel>(spec, parameters, switches, config.seed + 200);

  const auto steps = static_cast<std::int64_t>(std::llround(config.duration_s * config.imu_rate_hz));
  s.imu_truth.push_back(synthesizer.imu_truth(0.0));
  for (std::int64_t k = 1; k <= steps; ++k) {
    const ImuIncrement exact = synthesizer.increment(k);
    ImuIncrement measured = s.model->measure(exact, spec.reference_temperature_c);
    measured.delta_theta += config.extra_gyro_bias * exact.dt;
    measured.delta_velocity += config.extra_accel_bias * exact.dt;
    s.exact.push_back(exact);
    s.measured.push_back(measured);
    s.imu_truth.push_back(synthesizer.imu_truth(synthesizer.sample_time(k)));
    // The bias as the filter sees it: after the calibration (which removes the deterministic part).
    const Vec3 deterministic_gyro = config.deterministic_errors && config.calibrated ? parameters.gyro.turn_on_bias
                                                                                       : Vec3::Zero();
    const Vec3 deterministic_accel = config.deterministic_errors && config.calibrated ? parameters.accel.turn_on_bias
                                                                                        : Vec3::Zero();
    s.gyro_bias.push_back(s.model->true_gyro_bias() - deterministic_gyro + config.extra_gyro_bias);
    s.accel_bias.push_back(s.model->true_accel_bias() - deterministic_accel + config.extra_accel_bias);
  }

  // Frames: truth at the frame's true time, stamped t − offset on the camera clock.
  std::mt19937_64 rng(config.seed + 300);
  std::normal_distribution<double> normal(0.0, 1.0);
  auto in_outage = [&](double t) {
    for (const auto& o : config.outages) {
      if (t >= o.first && t < o.second) return true;
    }
    return false;
  };
  const Eigen::Isometry3d nav_world = rig.T_nav_world();
  for (int k = 1;; ++k) {
    const double t = k / config.camera_fps + config.camera_phase_s;
    if (t > config.duration_s - 0.01) break;
    if (in_outage(t)) continue;
    const KinematicState tip = synthesizer.tip_truth(t);
    const Vec3 tip_world = nav_world.inverse() * tip.position;
    std::vector<PixelObservation> observations;
    for (std::size_t c = 0; c < rig.size(); ++c) {
      observations.push_back({static_cast<int>(c), rig.project(c, tip_world), config.sigma_px});
    }
    const TriangulationResult fix = triangulate_nview(rig, observations);
    const Mat3 covariance_n = nav_world.linear() * fix.covariance * nav_world.linear().transpose();
    const Eigen::LLT<Mat3> llt(covariance_n);
    TipPositionMeasurement m;
    m.t_ns = seconds_to_ns(t - config.camera_time_offset_s);
    m.position_n = tip.position + llt.matrixL() * Vec3(normal(rng), normal(rng), normal(rng));
    m.covariance = covariance_n;
    s.tips.push_back(m);
    s.tip_truth_at_frames.push_back(tip.position);
    if (config.shaft) {
      const Vec3 axis = tip.q_nb * Vec3(0.0, 0.0, -1.0);
      const Vec3 helper = std::abs(axis.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
      const Vec3 e1 = axis.cross(helper).normalized(), e2 = axis.cross(e1);
      ShaftDirectionMeasurement d;
      d.t_ns = m.t_ns;
      d.direction_n =
          (axis + config.shaft_sigma_rad * (normal(rng) * e1 + normal(rng) * e2)).normalized();
      d.covariance = config.shaft_sigma_rad * config.shaft_sigma_rad * (Mat3::Identity() - axis * axis.transpose());
      s.shafts.push_back(d);
    }
  }

  // Initial state: truth plus an error drawn from the sigmas the filter is given (tip coordinates).
  const KinematicState& imu0 = s.imu_truth[0];
  s.initial.t_ns = 0;
  s.initial.position_sigma_m = config.initial_position_sigma_m;
  s.initial.velocity_sigma_m_s = config.initial_velocity_sigma_m_s;
  s.initial.attitude_sigma_rad = config.initial_attitude_sigma_rad;
  const Vec3 attitude_error = config.initial_attitude_sigma_rad * Vec3(normal(rng), normal(rng), normal(rng));
  s.initial.q_nb = quat_from_rotvec(-attitude_error) * imu0.q_nb;  // q_true = exp(φ) q̂
  s.initial.tip_position_n = imu0.position + imu0.q_nb * config.lever_arm_b +
                             config.initial_position_sigma_m * Vec3(normal(rng), normal(rng), normal(rng));
  s.initial.tip_velocity_n = imu0.velocity + imu0.q_nb * imu0.omega_b.cross(config.lever_arm_b) +
                             config.initial_velocity_sigma_m_s * Vec3(normal(rng), normal(rng), normal(rng));
  s.initial.omega_b = imu0.omega_b;

  s.options = EskfOptions::from_imu(s.model->noise_densities());
  s.options.lever_arm_b = Vec3(0.0, 0.0, 0.15);
  if (config.deterministic_errors && config.calibrated) s.options.calibration = s.model;
  return s;
}

/// [δp, δv, φ] of the filter's IMU point against the truth at `epoch`.
inline Eigen::Matrix<double, 9, 1> navigation_error(const Eskf& filter, const KinematicState& truth) {
  Eigen::Matrix<double, 9, 1> e;
  e.segment<3>(0) = truth.position - filter.nominal().imu.position;
  e.segment<3>(3) = truth.velocity - filter.nominal().imu.velocity;
  e.segment<3>(6) = rotvec_from_quat(truth.q_nb * filter.nominal().imu.q_nb.conjugate());
  return e;
}

/// Runs the filter with each measurement delivered right after the epoch nearest to it (on time) or
/// `delay_epochs` epochs later; calls observe(filter, epoch) after each epoch's updates.
template <typename Observe>
void run_filter(Eskf& filter, const Scenario& s, int delay_epochs, Observe&& observe, bool use_shaft = true) {
  filter.reset(s.initial);
  const double h = 1.0 / s.config.imu_rate_hz;
  auto due_epoch = [&](std::int64_t t_ns) {
    const double t = ns_to_seconds(t_ns) + filter.nominal().time_offset_s;
    return static_cast<std::int64_t>(std::llround(t / h)) + delay_epochs;
  };
  std::size_t next_tip = 0, next_shaft = 0;
  auto deliver = [&](std::int64_t epoch) {
    while (next_tip < s.tips.size() && due_epoch(s.tips[next_tip].t_ns) <= epoch) {
      filter.update_tip_position(s.tips[next_tip++]);
    }
    while (use_shaft && next_shaft < s.shafts.size() && due_epoch(s.shafts[next_shaft].t_ns) <= epoch) {
      filter.update_shaft_direction(s.shafts[next_shaft++]);
    }
  };
  deliver(0);
  observe(filter, std::int64_t{0});
  for (std::size_t k = 1; k <= s.measured.size(); ++k) {
    filter.propagate(s.measured[k - 1]);
    deliver(static_cast<std::int64_t>(k));
    observe(filter, static_cast<std::int64_t>(k));
  }
}

}  // namespace tiptrack::fusion::testing
