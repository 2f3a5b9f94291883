// Python bindings of TipTrack's ESKF (core/fusion/eskf*.hpp), its integrity monitor, RTS smoother and
// posterior Cramér–Rao bound: options classes, eskf_run over arrays (GIL released), eskf_pcrb, and the χ²
// and efficiency helpers. Quaternions [w, x, y, z]; SI units; times int64 ns.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "tiptrack/fusion/chi_square.hpp"
#include "tiptrack/fusion/eskf.hpp"
#include "tiptrack/fusion/integrity_monitor.hpp"
#include "tiptrack/fusion/pcrb.hpp"
#include "tiptrack/fusion/rts_smoother.hpp"
#include "tiptrack/imu/imu_error_model.hpp"

#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace py = pybind11;
using namespace tiptrack;
using namespace tiptrack::fusion;

namespace {

using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;
using Int64Array = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>;

DoubleArray shaped(const py::handle& object, std::vector<py::ssize_t> trailing, const char* name,
                   py::ssize_t rows = -1) {
  DoubleArray a = DoubleArray::ensure(object);
  if (!a) throw py::value_error(std::string(name) + " must be a numeric array");
  bool ok = a.ndim() == static_cast<py::ssize_t>(trailing.size() + 1) && (rows < 0 || a.shape(0) == rows);
  for (std::size_t i = 0; ok && i < trailing.size(); ++i) ok = a.shape(static_cast<py::ssize_t>(i + 1)) == trailing[i];
  if (!ok) {
    std::string shape = "(" + (rows < 0 ? std::string("N") : std::to_string(rows));
    for (py::ssize_t t : trailing) shape += ", " + std::to_string(t);
    throw py::value_error(std::string(name) + " must have shape " + shape + ")");
  }
  return a;
}

Int64Array times_of(const py::handle& object, const char* name, py::ssize_t rows = -1) {
  Int64Array a = Int64Array::ensure(object);
  if (!a || a.ndim() != 1 || (rows >= 0 && a.shape(0) != rows)) {
    throw py::value_error(std::string(name) + " must be a one-dimensional integer array" +
                          (rows >= 0 ? " of length " + std::to_string(rows) : std::string()));
  }
  return a;
}

Vec3 vec3_at(const double* p, py::ssize_t i) { return Vec3(p[3 * i], p[3 * i + 1], p[3 * i + 2]); }
Mat3 mat3_at(const double* p, py::ssize_t i) {
  Mat3 m;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) m(r, c) = p[9 * i + 3 * r + c];
  }
  return m;
}
void put_vec3(double* p, py::ssize_t i, const Vec3& v) {
  for (int j = 0; j < 3; ++j) p[3 * i + j] = v[j];
}
void put_mat3(double* p, py::ssize_t i, const Mat3& m) {
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) p[9 * i + 3 * r + c] = m(r, c);
  }
}
void put_quat(double* p, py::ssize_t i, const Quat& q) {
  p[4 * i] = q.w();
  p[4 * i + 1] = q.x();
  p[4 * i + 2] = q.y();
  p[4 * i + 3] = q.z();
}

std::int8_t outcome_code(UpdateOutcome o) {
  switch (o) {
    case UpdateOutcome::kAccepted: return 0;
    case UpdateOutcome::kRejectedByGate: return 1;
    default: return 2;
  }
}

TipInitialState initial_state(std::int64_t t0_ns, const Vec3& tip_position, const Vec3& tip_velocity,
                              const Eigen::Vector4d& q_wxyz, const Vec3& omega_b, double position_sigma_m,
                              double velocity_sigma_m_s, double attitude_sigma_rad) {
  if (!(q_wxyz.norm() > 0.0)) throw py::value_error("initial_q must be a non-zero quaternion [w, x, y, z]");
  TipInitialState s;
  s.t_ns = t0_ns;
  s.tip_position_n = tip_position;
  s.tip_velocity_n = tip_velocity;
  s.q_nb = Quat(q_wxyz[0], q_wxyz[1], q_wxyz[2], q_wxyz[3]).normalized();
  s.omega_b = omega_b;
  s.position_sigma_m = position_sigma_m;
  s.velocity_sigma_m_s = velocity_sigma_m_s;
  s.attitude_sigma_rad = attitude_sigma_rad;
  return s;
}

std::vector<ImuIncrement> increments_of(const py::handle& dtheta_in, const py::handle& dvel_in,
                                        const py::handle& dt_in, const py::handle& t_ns_in) {
  const DoubleArray dtheta = shaped(dtheta_in, {3}, "dtheta");
  const py::ssize_t n = dtheta.shape(0);
  const DoubleArray dvel = shaped(dvel_in, {3}, "dvel", n);
  const DoubleArray dt = shaped(dt_in, {}, "dt", n);
  const Int64Array t_ns = times_of(t_ns_in, "t_ns", n);
  std::vector<ImuIncrement> out(static_cast<std::size_t>(n));
  for (py::ssize_t i = 0; i < n; ++i) {
    ImuIncrement& inc = out[static_cast<std::size_t>(i)];
    inc.t_ns = t_ns.data()[i];
    inc.dt = dt.data()[i];
    if (!(inc.dt > 0.0)) throw py::value_error("dt must be positive (sample " + std::to_string(i) + ")");
    inc.delta_theta = vec3_at(dtheta.data(), i);
    inc.delta_velocity = vec3_at(dvel.data(), i);
  }
  return out;
}

std::vector<TipPositionMeasurement> tips_of(const py::handle& t_in, const py::handle& p_in, const py::handle& c_in) {
  std::vector<TipPositionMeasurement> out;
  if (t_in.is_none()) return out;
  const Int64Array t = times_of(t_in, "tip_t_ns");
  const py::ssize_t n = t.shape(0);
  const bool positions = !p_in.is_none();
  const DoubleArray p = positions ? shaped(p_in, {3}, "tip_position", n) : DoubleArray();
  const DoubleArray c = shaped(c_in, {3, 3}, "tip_covariance", n);
  for (py::ssize_t i = 0; i < n; ++i) {
    TipPositionMeasurement m;
    m.t_ns = t.data()[i];
    m.position_n = positions ? vec3_at(p.data(), i) : Vec3::Zero();
    m.covariance = mat3_at(c.data(), i);
    out.push_back(m);
  }
  return out;
}

std::vector<ShaftDirectionMeasurement> shafts_of(const py::handle& t_in, const py::handle& d_in,
                                                 const py::handle& c_in) {
  std::vector<ShaftDirectionMeasurement> out;
  if (t_in.is_none()) return out;
  const Int64Array t = times_of(t_in, "shaft_t_ns");
  const py::ssize_t n = t.shape(0);
  const DoubleArray d = shaped(d_in, {3}, "shaft_direction", n);
  const DoubleArray c = shaped(c_in, {3, 3}, "shaft_covariance", n);
  for (py::ssize_t i = 0; i < n; ++i) {
    ShaftDirectionMeasurement m;
    m.t_ns = t.data()[i];
    m.direction_n = vec3_at(d.data(), i);
    if (!(m.direction_n.norm() > 0.0)) throw py::value_error("shaft_direction must not be zero (row " + std::to_string(i) + ")");
    m.covariance = mat3_at(c.data(), i);
    out.push_back(m);
  }
  return out;
}

/// Per-epoch output arrays.
struct EpochArrays {
  explicit EpochArrays(py::ssize_t n)
      : t_ns(n), tip_position({n, py::ssize_t(3)}), tip_velocity({n, py::ssize_t(3)}), q({n, py::ssize_t(4)}),
        tip_covariance({n, py::ssize_t(3), py::ssize_t(3)}), attitude_covariance({n, py::ssize_t(3), py::ssize_t(3)}),
        gyro_bias({n, py::ssize_t(3)}), accel_bias({n, py::ssize_t(3)}) {}
  void put(py::ssize_t i, const TipEstimate& e, const EskfNominal& nominal) {
    t_ns.mutable_data()[i] = e.t_ns;
    put_vec3(tip_position.mutable_data(), i, e.tip_position_n);
    put_vec3(tip_velocity.mutable_data(), i, e.tip_velocity_n);
    put_quat(q.mutable_data(), i, e.q_nb);
    put_mat3(tip_covariance.mutable_data(), i, e.tip_position_covariance);
    put_mat3(attitude_covariance.mutable_data(), i, e.attitude_covariance);
    put_vec3(gyro_bias.mutable_data(), i, nominal.gyro_bias);
    put_vec3(accel_bias.mutable_data(), i, nominal.accel_bias);
  }
  void into(py::dict& d, const std::string& prefix) const {
    d[(prefix + "t_ns").c_str()] = t_ns;
    d[(prefix + "tip_position").c_str()] = tip_position;
    d[(prefix + "tip_velocity").c_str()] = tip_velocity;
    d[(prefix + "q").c_str()] = q;
    d[(prefix + "tip_covariance").c_str()] = tip_covariance;
    d[(prefix + "attitude_covariance").c_str()] = attitude_covariance;
    d[(prefix + "gyro_bias").c_str()] = gyro_bias;
    d[(prefix + "accel_bias").c_str()] = accel_bias;
  }
  py::array_t<std::int64_t> t_ns;
  py::array_t<double> tip_position, tip_velocity, q, tip_covariance, attitude_covariance, gyro_bias, accel_bias;
};

py::dict run_eskf(const EskfOptions& options, const TipInitialState& initial, const std::vector<ImuIncrement>& imu,
                  const std::vector<TipPositionMeasurement>& tips, const std::vector<ShaftDirectionMeasurement>& shafts,
                  const std::optional<std::vector<std::int64_t>>& tip_arrival,
                  const std::optional<std::vector<std::int64_t>>& shaft_arrival,
                  const IntegrityOptions& integrity_options) {
  const auto epochs = static_cast<py::ssize_t>(imu.size() + 1);
  EpochArrays out(epochs);
  py::array_t<bool> alarm(epochs), alarm_steady(epochs), consistency_alarm(epochs);
  py::array_t<double> tip_bound(epochs), attitude_bound(epochs);
  py::array_t<std::int8_t> tip_outcome(static_cast<py::ssize_t>(tips.size())),
      shaft_outcome(static_cast<py::ssize_t>(shafts.size()));
  py::array_t<double> tip_nis(static_cast<py::ssize_t>(tips.size())), shaft_nis(static_cast<py::ssize_t>(shafts.size()));
  std::fill(tip_outcome.mutable_data(), tip_outcome.mutable_data() + tips.size(), std::int8_t{2});
  std::fill(shaft_outcome.mutable_data(), shaft_outcome.mutable_data() + shafts.size(), std::int8_t{2});
  std::fill(tip_nis.mutable_data(), tip_nis.mutable_data() + tips.size(), std::numeric_limits<double>::quiet_NaN());
  std::fill(shaft_nis.mutable_data(), shaft_nis.mutable_data() + shafts.size(), std::numeric_limits<double>::quiet_NaN());
  EskfDiagnostics diagnostics;
  {
    py::gil_scoped_release release;
    Eskf filter(options);
    IntegrityMonitor monitor(integrity_options);
    filter.reset(initial);
    // Delivery: after the epoch at or after the arrival time; by default right after the epoch nearest to
    // the measurement (on time).
    struct Pending {
      std::int64_t arrival;
      bool shaft;
      std::size_t index;
    };
    std::vector<Pending> pending;
    for (std::size_t i = 0; i < tips.size(); ++i) pending.push_back({tip_arrival ? (*tip_arrival)[i] : -1, false, i});
    for (std::size_t i = 0; i < shafts.size(); ++i) {
      pending.push_back({shaft_arrival ? (*shaft_arrival)[i] : -1, true, i});
    }
    auto default_arrival = [&](std::int64_t t_ns) {
      // The midpoint rule: due at epoch k when t' ≤ (t_k + t_{k+1})/2; as an arrival time, the epoch itself.
      const std::int64_t t = t_ns + seconds_to_ns(options.time_offset_s);
      std::size_t k = 0;
      const auto upper = std::lower_bound(imu.begin(), imu.end(), t,
                                          [](const ImuIncrement& inc, std::int64_t value) { return inc.t_ns < value; });
      k = static_cast<std::size_t>(upper - imu.begin());  // first epoch (1-based k+1) with t_{k+1} ≥ t
      const std::int64_t after = k < imu.size() ? imu[k].t_ns : std::numeric_limits<std::int64_t>::max();
      const std::int64_t before = k == 0 ? initial.t_ns : imu[k - 1].t_ns;
      return (t - before <= after - t) ? before : after;
    };
    for (Pending& p : pending) {
      if (p.arrival < 0) p.arrival = default_arrival(p.shaft ? shafts[p.index].t_ns : tips[p.index].t_ns);
    }
    std::stable_sort(pending.begin(), pending.end(), [](const Pending& a, const Pending& b) {
      return a.arrival != b.arrival ? a.arrival < b.arrival : (!a.shaft && b.shaft);
    });
    std::size_t next = 0;
    std::int64_t accepted = 0;
    for (py::ssize_t k = 0; k < epochs; ++k) {
      if (k > 0) filter.propagate(imu[static_cast<std::size_t>(k - 1)]);
      const std::int64_t now = filter.nominal().imu.t_ns;
      while (next < pending.size() && pending[next].arrival <= now) {
        const Pending& p = pending[next++];
        if (p.shaft) {
          shaft_outcome.mutable_data()[p.index] = outcome_code(filter.update_shaft_direction(shafts[p.index]));
          shaft_nis.mutable_data()[p.index] = filter.last_nis();
        } else {
          tip_outcome.mutable_data()[p.index] = outcome_code(filter.update_tip_position(tips[p.index]));
          tip_nis.mutable_data()[p.index] = filter.last_nis();
        }
      }
      const TipEstimate e = filter.estimate();
      const IntegrityStatus status = monitor.update(e, filter.diagnostics().accepted > accepted);
      accepted = filter.diagnostics().accepted;
      out.put(k, e, filter.nominal());
      alarm.mutable_data()[k] = status.alarm;
      alarm_steady.mutable_data()[k] = status.steady;
      consistency_alarm.mutable_data()[k] = status.consistency;
      tip_bound.mutable_data()[k] = status.tip_bound_m;
      attitude_bound.mutable_data()[k] = status.attitude_bound_rad;
    }
    diagnostics = filter.diagnostics();
  }
  py::dict d;
  out.into(d, "");
  d["alarm"] = alarm;
  d["alarm_steady"] = alarm_steady;
  d["consistency_alarm"] = consistency_alarm;
  d["tip_bound_m"] = tip_bound;
  d["attitude_bound_rad"] = attitude_bound;
  d["tip_outcome"] = tip_outcome;
  d["tip_nis"] = tip_nis;
  d["shaft_outcome"] = shaft_outcome;
  d["shaft_nis"] = shaft_nis;
  py::dict diag;
  diag["propagations"] = diagnostics.propagations;
  diag["replayed_epochs"] = diagnostics.replayed_epochs;
  diag["stale_measurements"] = diagnostics.stale_measurements;
  diag["future_measurements"] = diagnostics.future_measurements;
  diag["accepted"] = diagnostics.accepted;
  diag["rejected_by_gate"] = diagnostics.rejected_by_gate;
  diag["saturated_epochs"] = diagnostics.saturated_epochs;
  diag["reinitializations"] = diagnostics.reinitializations;
  diag["rebuilt_attitudes"] = diagnostics.rebuilt_attitudes;
  d["diagnostics"] = diag;
  return d;
}

}  // namespace

void bind_fusion_eskf(py::module_& m) {
  py::enum_<BiasModel>(m, "EskfBiasModel")
      .value("random_walk", BiasModel::kRandomWalk)
      .value("gauss_markov", BiasModel::kGaussMarkov);

  py::class_<EskfNoise>(m, "EskfNoise", "ESKF process noise, continuous-time densities (SI).")
      .def(py::init<>())
      .def_readwrite("gyro_white", &EskfNoise::gyro_white)
      .def_readwrite("accel_white", &EskfNoise::accel_white)
      .def_readwrite("gyro_bias_drift", &EskfNoise::gyro_bias_drift)
      .def_readwrite("accel_bias_drift", &EskfNoise::accel_bias_drift)
      .def_readwrite("gyro_bias_correlation_time_s", &EskfNoise::gyro_bias_correlation_time_s)
      .def_readwrite("accel_bias_correlation_time_s", &EskfNoise::accel_bias_correlation_time_s)
      .def_readwrite("bias_model", &EskfNoise::bias_model)
      .def_readwrite("gyro_scale_drift", &EskfNoise::gyro_scale_drift)
      .def_readwrite("accel_scale_drift", &EskfNoise::accel_scale_drift)
      .def_readwrite("time_offset_drift", &EskfNoise::time_offset_drift)
      .def_readwrite("lever_arm_drift", &EskfNoise::lever_arm_drift);

  py::class_<EskfInitialUncertainty>(m, "EskfInitialUncertainty", "1σ at reset of the sensor and rig states.")
      .def(py::init<>())
      .def_readwrite("gyro_bias_sigma", &EskfInitialUncertainty::gyro_bias_sigma)
      .def_readwrite("accel_bias_sigma", &EskfInitialUncertainty::accel_bias_sigma)
      .def_readwrite("gyro_scale_sigma", &EskfInitialUncertainty::gyro_scale_sigma)
      .def_readwrite("accel_scale_sigma", &EskfInitialUncertainty::accel_scale_sigma)
      .def_readwrite("time_offset_sigma_s", &EskfInitialUncertainty::time_offset_sigma_s)
      .def_readwrite("lever_arm_sigma_m", &EskfInitialUncertainty::lever_arm_sigma_m);

  py::class_<EskfBlocks>(m, "EskfBlocks", "The optional error-state blocks.")
      .def(py::init<>())
      .def_readwrite("gyro_scale", &EskfBlocks::gyro_scale)
      .def_readwrite("accel_scale", &EskfBlocks::accel_scale)
      .def_readwrite("time_offset", &EskfBlocks::time_offset)
      .def_readwrite("lever_arm", &EskfBlocks::lever_arm);

  py::class_<ConsistencyOptions>(m, "ConsistencyOptions",
                                 "The ESKF's consistency test with its tip fixes (core/fusion/consistency_monitor.hpp).")
      .def(py::init<>())
      .def_readwrite("enabled", &ConsistencyOptions::enabled)
      .def_readwrite("window_fixes", &ConsistencyOptions::window_fixes)
      .def_readwrite("window_false_alarm", &ConsistencyOptions::window_false_alarm)
      .def_readwrite("gated_run", &ConsistencyOptions::gated_run);

  py::class_<EskfReinitialization>(m, "EskfReinitialization",
                                   "How the ESKF re-initializes from vision (core/fusion/eskf_options.hpp).")
      .def(py::init<>())
      .def_readwrite("max_fix_span_s", &EskfReinitialization::max_fix_span_s)
      .def_readwrite("acceleration_allowance_m_s2", &EskfReinitialization::acceleration_allowance_m_s2)
      .def_readwrite("velocity_sigma_m_s", &EskfReinitialization::velocity_sigma_m_s)
      .def_readwrite("about_shaft_sigma_rad", &EskfReinitialization::about_shaft_sigma_rad)
      .def_readwrite("gravity_window_s", &EskfReinitialization::gravity_window_s)
      .def_readwrite("max_shaft_age_s", &EskfReinitialization::max_shaft_age_s);

  py::class_<IntegrityOptions>(m, "IntegrityOptions", "The integrity monitor (core/fusion/integrity_monitor.hpp).")
      .def(py::init<>())
      .def_readwrite("tip_limit_m", &IntegrityOptions::tip_limit_m)
      .def_readwrite("attitude_limit_rad", &IntegrityOptions::attitude_limit_rad)
      .def_readwrite("sigma_multiplier", &IntegrityOptions::sigma_multiplier)
      .def_readwrite("clear_fraction", &IntegrityOptions::clear_fraction)
      .def_readwrite("anchor_fixes", &IntegrityOptions::anchor_fixes)
      .def_readwrite("clear_dwell_s", &IntegrityOptions::clear_dwell_s)
      .def_readwrite("steady_raises", &IntegrityOptions::steady_raises)
      .def_readwrite("steady_window_s", &IntegrityOptions::steady_window_s)
      .def_readwrite("steady_clear_dwell_s", &IntegrityOptions::steady_clear_dwell_s);

  py::class_<EskfOptions>(m, "EskfOptions", "Options of TipTrack's error-state EKF (core/fusion/eskf_options.hpp).")
      .def(py::init<>())
      .def_static(
          "from_imu_model",
          [](const imu::ImuErrorModel& model, bool ranges, bool calibrate) {
            EskfOptions o = ranges ? EskfOptions::from_imu(model.noise_densities(), model.spec())
                                   : EskfOptions::from_imu(model.noise_densities());
            if (calibrate) o.calibration = std::make_shared<const imu::ImuErrorModel>(model);
            return o;
          },
          py::arg("model"), py::arg("ranges") = true, py::arg("calibrate") = false,
          "Noise and bias sigmas from the model's noise_densities(); ranges: flag clipped samples with the spec's "
          "ranges; calibrate: correct every increment with (a copy of) this model first.")
      .def_readwrite("noise", &EskfOptions::noise)
      .def_readwrite("initial", &EskfOptions::initial)
      .def_readwrite("blocks", &EskfOptions::blocks)
      .def_readwrite("lever_arm_b", &EskfOptions::lever_arm_b)
      .def_readwrite("time_offset_s", &EskfOptions::time_offset_s)
      .def_readwrite("gyro_bias", &EskfOptions::gyro_bias)
      .def_readwrite("accel_bias", &EskfOptions::accel_bias)
      .def_readwrite("shaft_axis_b", &EskfOptions::shaft_axis_b)
      .def_readwrite("gate_probability", &EskfOptions::gate_probability)
      .def_readwrite("max_extrapolation_s", &EskfOptions::max_extrapolation_s)
      .def_readwrite("snapshot_stride", &EskfOptions::snapshot_stride)
      .def_readwrite("gyro_range_rad_s", &EskfOptions::gyro_range_rad_s)
      .def_readwrite("accel_range_m_s2", &EskfOptions::accel_range_m_s2)
      .def_readwrite("saturated_rate_sigma_rad_s", &EskfOptions::saturated_rate_sigma_rad_s)
      .def_readwrite("saturated_force_sigma_m_s2", &EskfOptions::saturated_force_sigma_m_s2)
      .def_readwrite("consistency", &EskfOptions::consistency)
      .def_readwrite("reinitialization", &EskfOptions::reinitialization)
      .def_property_readonly("calibrated", [](const EskfOptions& o) { return static_cast<bool>(o.calibration); });

  m.def(
      "eskf_run",
      [](const EskfOptions& options, const py::handle& dtheta, const py::handle& dvel, const py::handle& dt,
         const py::handle& t_ns, const Vec3& initial_tip_position, const Vec3& initial_tip_velocity,
         const Eigen::Vector4d& initial_q, const Vec3& initial_omega_b, std::int64_t t0_ns, double position_sigma_m,
         double velocity_sigma_m_s, double attitude_sigma_rad, const py::handle& tip_t_ns,
         const py::handle& tip_position, const py::handle& tip_covariance, const py::handle& tip_arrival_t_ns,
         const py::handle& shaft_t_ns, const py::handle& shaft_direction, const py::handle& shaft_covariance,
         const py::handle& shaft_arrival_t_ns, double tip_limit_m, double attitude_limit_rad, double sigma_multiplier,
         bool smooth, double clear_fraction, double clear_dwell_s, int anchor_fixes, int steady_raises,
         double steady_window_s, double steady_clear_dwell_s) {
        const TipInitialState initial =
            initial_state(t0_ns, initial_tip_position, initial_tip_velocity, initial_q, initial_omega_b,
                          position_sigma_m, velocity_sigma_m_s, attitude_sigma_rad);
        const std::vector<ImuIncrement> imu = increments_of(dtheta, dvel, dt, t_ns);
        const std::vector<TipPositionMeasurement> tips = tips_of(tip_t_ns, tip_position, tip_covariance);
        const std::vector<ShaftDirectionMeasurement> shafts = shafts_of(shaft_t_ns, shaft_direction, shaft_covariance);
        auto arrivals = [](const py::handle& h, std::size_t n, const char* name) {
          std::optional<std::vector<std::int64_t>> out;
          if (h.is_none()) return out;
          const Int64Array a = times_of(h, name, static_cast<py::ssize_t>(n));
          out.emplace(a.data(), a.data() + n);
          return out;
        };
        IntegrityOptions integrity;
        integrity.tip_limit_m = tip_limit_m;
        integrity.attitude_limit_rad = attitude_limit_rad;
        integrity.sigma_multiplier = sigma_multiplier;
        integrity.clear_fraction = clear_fraction;
        integrity.clear_dwell_s = clear_dwell_s;
        integrity.anchor_fixes = anchor_fixes;
        integrity.steady_raises = steady_raises;
        integrity.steady_window_s = steady_window_s;
        integrity.steady_clear_dwell_s = steady_clear_dwell_s;
        try {
          py::dict result = run_eskf(options, initial, imu, tips, shafts, arrivals(tip_arrival_t_ns, tips.size(), "tip_arrival_t_ns"),
                                     arrivals(shaft_arrival_t_ns, shafts.size(), "shaft_arrival_t_ns"), integrity);
          if (smooth) {
            StoredRun run{initial, imu, tips, shafts};
            SmoothedRun smoothed;
            {
              py::gil_scoped_release release;
              smoothed = smooth_stored_run(options, run);
            }
            EpochArrays s(static_cast<py::ssize_t>(smoothed.smoothed.size()));
            for (std::size_t k = 0; k < smoothed.smoothed.size(); ++k) {
              s.put(static_cast<py::ssize_t>(k), smoothed.smoothed[k], smoothed.smoothed_nominal[k]);
            }
            s.into(result, "smoothed_");
          }
          return result;
        } catch (const std::invalid_argument& error) {
          throw py::value_error(error.what());
        }
      },
      py::arg("options"), py::arg("dtheta"), py::arg("dvel"), py::arg("dt"), py::arg("t_ns"),
      py::arg("initial_tip_position"), py::arg("initial_tip_velocity") = Vec3::Zero(),
      py::arg("initial_q") = Eigen::Vector4d(1.0, 0.0, 0.0, 0.0), py::arg("initial_omega_b") = Vec3::Zero(),
      py::arg("t0_ns") = 0, py::arg("position_sigma_m") = 0.5e-3, py::arg("velocity_sigma_m_s") = 1e-3,
      py::arg("attitude_sigma_rad") = 0.01, py::arg("tip_t_ns") = py::none(), py::arg("tip_position") = py::none(),
      py::arg("tip_covariance") = py::none(), py::arg("tip_arrival_t_ns") = py::none(),
      py::arg("shaft_t_ns") = py::none(), py::arg("shaft_direction") = py::none(),
      py::arg("shaft_covariance") = py::none(), py::arg("shaft_arrival_t_ns") = py::none(),
      py::arg("tip_limit_m") = 1e-3, py::arg("attitude_limit_rad") = M_PI / 180.0, py::arg("sigma_multiplier") = IntegrityOptions{}.sigma_multiplier,
      py::arg("smooth") = false, py::arg("clear_fraction") = IntegrityOptions{}.clear_fraction,
      py::arg("clear_dwell_s") = IntegrityOptions{}.clear_dwell_s,
      py::arg("anchor_fixes") = IntegrityOptions{}.anchor_fixes,
      py::arg("steady_raises") = IntegrityOptions{}.steady_raises,
      py::arg("steady_window_s") = IntegrityOptions{}.steady_window_s,
      py::arg("steady_clear_dwell_s") = IntegrityOptions{}.steady_clear_dwell_s,
      "Run the ESKF over N IMU increments (N×3 dtheta rad, N×3 dvel m/s, N dt s, N t_ns) from the initial tip "
      "state, with tip fixes (M tip_t_ns, M×3 tip_position, M×3×3 tip_covariance m²) and shaft directions "
      "(K times, K×3 unit vectors, K×3×3 rank-2 covariances). A measurement is delivered after the epoch at or "
      "after its arrival time (default: right after the epoch nearest to it). Returns per epoch (N+1, epoch 0 = "
      "the initial state): t_ns, tip_position, tip_velocity, q [w,x,y,z], tip_covariance, attitude_covariance, "
      "gyro_bias, accel_bias, alarm, alarm_steady, consistency_alarm, tip_bound_m, attitude_bound_rad (the alarm "
      "from the integrity monitor with the limits, multiplier, clearing dwell and steady state given); per measurement: tip_outcome / "
      "shaft_outcome (0 accepted, 1 rejected by the gate, 2 not used), tip_nis / shaft_nis; diagnostics. With "
      "smooth=True also smoothed_* (RTS, measurements on time).");

  m.def(
      "eskf_pcrb",
      [](const EskfOptions& options, const py::handle& dtheta, const py::handle& dvel, const py::handle& dt,
         const py::handle& t_ns, const py::handle& imu_position, const py::handle& imu_velocity,
         const py::handle& imu_acceleration, const py::handle& imu_q, const py::handle& imu_omega_b,
         const py::handle& imu_omega_dot_b, std::int64_t t0_ns, double position_sigma_m, double velocity_sigma_m_s,
         double attitude_sigma_rad, const py::handle& tip_t_ns, const py::handle& tip_covariance,
         const py::handle& shaft_t_ns, const py::handle& shaft_direction, const py::handle& shaft_covariance) {
        PcrbTruth truth;
        truth.increments = increments_of(dtheta, dvel, dt, t_ns);
        const auto epochs = static_cast<py::ssize_t>(truth.increments.size() + 1);
        const DoubleArray p = shaped(imu_position, {3}, "imu_position", epochs);
        const DoubleArray v = shaped(imu_velocity, {3}, "imu_velocity", epochs);
        const DoubleArray a = shaped(imu_acceleration, {3}, "imu_acceleration", epochs);
        const DoubleArray q = shaped(imu_q, {4}, "imu_q", epochs);
        const DoubleArray w = shaped(imu_omega_b, {3}, "imu_omega_b", epochs);
        const DoubleArray wd = shaped(imu_omega_dot_b, {3}, "imu_omega_dot_b", epochs);
        for (py::ssize_t k = 0; k < epochs; ++k) {
          KinematicState s;
          s.position = vec3_at(p.data(), k);
          s.velocity = vec3_at(v.data(), k);
          s.acceleration = vec3_at(a.data(), k);
          const double* qq = q.data() + 4 * k;
          s.q_nb = Quat(qq[0], qq[1], qq[2], qq[3]).normalized();
          s.omega_b = vec3_at(w.data(), k);
          s.omega_dot_b = vec3_at(wd.data(), k);
          truth.imu.push_back(s);
        }
        const std::vector<TipPositionMeasurement> tips = tips_of(tip_t_ns, py::none(), tip_covariance);
        const std::vector<ShaftDirectionMeasurement> shafts = shafts_of(shaft_t_ns, shaft_direction, shaft_covariance);
        TipInitialState initial;
        initial.t_ns = t0_ns;
        initial.position_sigma_m = position_sigma_m;
        initial.velocity_sigma_m_s = velocity_sigma_m_s;
        initial.attitude_sigma_rad = attitude_sigma_rad;
        PcrbResult result;
        try {
          py::gil_scoped_release release;
          result = posterior_cramer_rao_bound(options, initial, truth, tips, shafts);
        } catch (const std::invalid_argument& error) {
          throw py::value_error(error.what());
        }
        py::array_t<std::int64_t> times(epochs);
        py::array_t<double> tip_bound({epochs, py::ssize_t(3), py::ssize_t(3)}),
            attitude_bound({epochs, py::ssize_t(3), py::ssize_t(3)});
        for (py::ssize_t k = 0; k < epochs; ++k) {
          times.mutable_data()[k] = result.t_ns[static_cast<std::size_t>(k)];
          put_mat3(tip_bound.mutable_data(), k, result.tip_position[static_cast<std::size_t>(k)]);
          put_mat3(attitude_bound.mutable_data(), k, result.attitude[static_cast<std::size_t>(k)]);
        }
        py::dict d;
        d["t_ns"] = times;
        d["tip_bound"] = tip_bound;
        d["attitude_bound"] = attitude_bound;
        return d;
      },
      py::arg("options"), py::arg("dtheta"), py::arg("dvel"), py::arg("dt"), py::arg("t_ns"), py::arg("imu_position"),
      py::arg("imu_velocity"), py::arg("imu_acceleration"), py::arg("imu_q"), py::arg("imu_omega_b"),
      py::arg("imu_omega_dot_b"), py::arg("t0_ns") = 0, py::arg("position_sigma_m") = 0.5e-3,
      py::arg("velocity_sigma_m_s") = 1e-3, py::arg("attitude_sigma_rad") = 0.01, py::arg("tip_t_ns") = py::none(),
      py::arg("tip_covariance") = py::none(), py::arg("shaft_t_ns") = py::none(),
      py::arg("shaft_direction") = py::none(), py::arg("shaft_covariance") = py::none(),
      "Posterior Cramér–Rao bound of the ESKF's model along the true trajectory: exact increments (N), the IMU "
      "point's true state at epochs 0..N (imu_* arrays as ImuSynthesizer.truth gives them, q [w,x,y,z]), the "
      "measurement times and covariances. Returns t_ns, tip_bound (N+1×3×3, m²), attitude_bound (rad²).");

  m.def(
      "pcrb_efficiency",
      [](double achieved_tip_rms_m, const py::handle& tip_bound, std::size_t first) {
        const DoubleArray b = shaped(tip_bound, {3, 3}, "tip_bound");
        std::vector<Mat3> bounds;
        for (py::ssize_t i = 0; i < b.shape(0); ++i) bounds.push_back(mat3_at(b.data(), i));
        return pcrb_efficiency(achieved_tip_rms_m, bounds, first);
      },
      py::arg("achieved_tip_rms_m"), py::arg("tip_bound"), py::arg("first") = 0,
      "Achieved tip RMS / √(mean trace of the bound from index `first` on).");
  m.def("chi_square_quantile", &chi_square_quantile, py::arg("probability"), py::arg("dof"));
}
