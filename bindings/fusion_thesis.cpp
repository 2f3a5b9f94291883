// Python bindings of core/fusion's thesis filters (continuous, switch, modified) and the reference
// estimators (vision-only, sdins-only), through the core's filter factory (which also makes "eskf"):
//   settings = _core.TipFilterSettings(); settings.set_imu_noise(model)
//   out = _core.run_tip_filter("switch", settings, initial, dtheta, dvel, dt, t_ns, meas_t_ns, meas_position,
//                              meas_covariance)
// and, step by step, _core.TipFilterRunner(name, settings). The interface types (TipFilter, TipInitialState,
// TipEstimate) are not registered as Python classes — the initial state is a dict and estimates are dicts —
// so that other bindings of the same interface cannot collide with these. Quaternions [w, x, y, z], SI,
// time stamps int64 ns.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "tiptrack/fusion/filter_factory.hpp"

#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace py = pybind11;
using namespace tiptrack;
using namespace tiptrack::fusion;

namespace {

using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;
using IntArray = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>;

std::unique_ptr<TipFilter> make_filter(const std::string& name, const TipFilterSettings& settings) {
  try {
    return TipFilterFactory().make(name, settings);  // the core's: thesis, reference and ESKF filters
  } catch (const std::invalid_argument& error) {
    throw py::value_error(error.what());
  }
}

DoubleArray rows_of(const py::handle& object, py::ssize_t cols, const char* name) {
  DoubleArray a = DoubleArray::ensure(object);
  if (!a) throw py::value_error(std::string(name) + " must be a numeric array");
  if (a.ndim() == 1 && a.shape(0) == cols) a = a.reshape({py::ssize_t(1), cols});
  if (a.ndim() != 2 || a.shape(1) != cols) {
    throw py::value_error(std::string(name) + " must have shape (N, " + std::to_string(cols) + ")");
  }
  return a;
}

Vec3 vec3_of(const py::handle& object, const char* name) {
  DoubleArray a = DoubleArray::ensure(object);
  if (!a || a.size() != 3) throw py::value_error(std::string(name) + " must have three components");
  return Vec3(a.data()[0], a.data()[1], a.data()[2]);
}

Quat quat_of(const py::handle& object, const char* name) {
  DoubleArray a = DoubleArray::ensure(object);
  if (!a || a.size() != 4) throw py::value_error(std::string(name) + " must be a quaternion [w, x, y, z]");
  const Quat q(a.data()[0], a.data()[1], a.data()[2], a.data()[3]);
  if (!(q.norm() > 0.0)) throw py::value_error(std::string(name) + " must be a non-zero quaternion");
  return q.normalized();
}

/// The initial state from a dict: tip_position, tip_velocity, q_nb (required: tip_position, q_nb).
TipInitialState initial_from_dict(const py::dict& d) {
  TipInitialState s;
  for (const auto& item : d) {
    const std::string key = py::str(item.first);
    if (key != "t_ns" && key != "tip_position" && key != "tip_velocity" && key != "q_nb" && key != "omega_b" &&
        key != "position_sigma_m" && key != "velocity_sigma_m_s" && key != "attitude_sigma_rad") {
      throw py::key_error("initial: unknown key '" + key +
                          "' (t_ns, tip_position, tip_velocity, q_nb, omega_b, position_sigma_m, "
                          "velocity_sigma_m_s, attitude_sigma_rad)");
    }
  }
  if (!d.contains("tip_position") || !d.contains("q_nb")) {
    throw py::key_error("initial needs at least tip_position and q_nb");
  }
  if (d.contains("t_ns")) s.t_ns = d["t_ns"].cast<std::int64_t>();
  s.tip_position_n = vec3_of(d["tip_position"], "initial['tip_position']");
  s.q_nb = quat_of(d["q_nb"], "initial['q_nb']");
  if (d.contains("tip_velocity")) s.tip_velocity_n = vec3_of(d["tip_velocity"], "initial['tip_velocity']");
  if (d.contains("omega_b")) s.omega_b = vec3_of(d["omega_b"], "initial['omega_b']");
  if (d.contains("position_sigma_m")) s.position_sigma_m = d["position_sigma_m"].cast<double>();
  if (d.contains("velocity_sigma_m_s")) s.velocity_sigma_m_s = d["velocity_sigma_m_s"].cast<double>();
  if (d.contains("attitude_sigma_rad")) s.attitude_sigma_rad = d["attitude_sigma_rad"].cast<double>();
  if (!(s.position_sigma_m > 0.0) || !(s.velocity_sigma_m_s > 0.0) || !(s.attitude_sigma_rad > 0.0)) {
    throw py::value_error("initial: the sigmas must be positive");
  }
  return s;
}

py::dict estimate_to_dict(const TipEstimate& e) {
  py::dict d;
  d["t_ns"] = e.t_ns;
  d["tip_position"] = e.tip_position_n;
  d["tip_velocity"] = e.tip_velocity_n;
  d["q_nb"] = Eigen::Vector4d(e.q_nb.w(), e.q_nb.x(), e.q_nb.y(), e.q_nb.z());
  d["tip_position_covariance"] = e.tip_position_covariance;
  d["attitude_covariance"] = e.attitude_covariance;
  d["valid"] = e.valid;
  return d;
}

const char* outcome_name(UpdateOutcome o) {
  switch (o) {
    case UpdateOutcome::kAccepted: return "accepted";
    case UpdateOutcome::kRejectedByGate: return "rejected";
    case UpdateOutcome::kIgnored: return "ignored";
  }
  return "?";
}

/// N×3×3 covariances, or one 3×3 for all, or N×3 diagonals.
struct CovarianceArray {
  DoubleArray data;
  enum class Kind { kFull, kShared, kDiagonal } kind = Kind::kFull;
  CovarianceArray(const py::handle& object, py::ssize_t n) {
    data = DoubleArray::ensure(object);
    if (!data) throw py::value_error("meas_covariance must be a numeric array");
    if (data.ndim() == 3 && data.shape(0) == n && data.shape(1) == 3 && data.shape(2) == 3) kind = Kind::kFull;
    else if (data.ndim() == 2 && data.shape(0) == 3 && data.shape(1) == 3 && n != 3) kind = Kind::kShared;
    else if (data.ndim() == 2 && data.shape(0) == n && data.shape(1) == 3) kind = Kind::kDiagonal;
    else throw py::value_error("meas_covariance must have shape (M, 3, 3), (3, 3) or (M, 3) (variances, m²)");
  }
  Mat3 at(py::ssize_t i) const {
    const double* p = data.data();
    Mat3 c = Mat3::Zero();
    if (kind == Kind::kDiagonal) {
      for (int j = 0; j < 3; ++j) c(j, j) = p[3 * i + j];
      return c;
    }
    const double* m = kind == Kind::kFull ? p + 9 * i : p;
    for (int r = 0; r < 3; ++r) {
      for (int col = 0; col < 3; ++col) c(r, col) = m[3 * r + col];
    }
    return c;
  }
};

py::dict run_tip_filter(const std::string& name, const TipFilterSettings& settings, const py::dict& initial,
                        const py::handle& dtheta_in, const py::handle& dvel_in, const py::handle& dt_in,
                        const py::handle& t_ns_in, const py::handle& meas_t_ns_in, const py::handle& meas_position_in,
                        const py::handle& meas_covariance_in, const py::object& meas_available_t_ns_in) {
  const std::unique_ptr<TipFilter> filter = make_filter(name, settings);
  const TipInitialState start = initial_from_dict(initial);
  const DoubleArray dtheta = rows_of(dtheta_in, 3, "dtheta");
  const py::ssize_t n = dtheta.shape(0);
  const DoubleArray dvel = rows_of(dvel_in, 3, "dvel");
  if (dvel.shape(0) != n) throw py::value_error("dvel must have as many rows as dtheta");
  DoubleArray dt = DoubleArray::ensure(dt_in);
  if (!dt || !(dt.ndim() == 0 || (dt.ndim() == 1 && dt.shape(0) == n))) {
    throw py::value_error("dt must be a scalar or have length N (as dtheta)");
  }
  const IntArray t_ns = IntArray::ensure(t_ns_in);
  if (!t_ns || t_ns.ndim() != 1 || t_ns.shape(0) != n) throw py::value_error("t_ns must be an int64 array of length N");
  const IntArray meas_t = IntArray::ensure(meas_t_ns_in);
  if (!meas_t || meas_t.ndim() != 1) throw py::value_error("meas_t_ns must be a one-dimensional int64 array");
  const py::ssize_t m = meas_t.shape(0);
  const DoubleArray meas_position = m > 0 ? rows_of(meas_position_in, 3, "meas_position") : DoubleArray(std::vector<py::ssize_t>{0, 3});
  if (meas_position.shape(0) != m) throw py::value_error("meas_position must have as many rows as meas_t_ns");
  const std::optional<CovarianceArray> covariance =
      m > 0 ? std::optional<CovarianceArray>(CovarianceArray(meas_covariance_in, m)) : std::nullopt;
  IntArray available = meas_t;
  if (!meas_available_t_ns_in.is_none()) {
    available = IntArray::ensure(meas_available_t_ns_in);
    if (!available || available.ndim() != 1 || available.shape(0) != m) {
      throw py::value_error("meas_available_t_ns must be an int64 array of length M (as meas_t_ns)");
    }
  }
  for (py::ssize_t j = 1; j < m; ++j) {
    if (available.data()[j] < available.data()[j - 1]) {
      throw py::value_error("measurements must be in order of availability (meas_available_t_ns, or meas_t_ns, "
                            "decreases at index " + std::to_string(j) + ")");
    }
  }
  for (py::ssize_t i = 0; i < n; ++i) {
    const double h = dt.ndim() == 0 ? *dt.data() : dt.data()[i];
    if (!(h > 0.0)) throw py::value_error("dt must be positive (sample " + std::to_string(i) + ")");
  }

  DoubleArray position(std::vector<py::ssize_t>{n, 3}), velocity(std::vector<py::ssize_t>{n, 3}), q(std::vector<py::ssize_t>{n, 4});
  DoubleArray position_cov(std::vector<py::ssize_t>{n, 3, 3}), attitude_cov(std::vector<py::ssize_t>{n, 3, 3});
  py::array_t<bool> valid(n);
  py::array_t<std::int64_t> out_t(n);
  py::array_t<std::int8_t> outcome(m);
  DoubleArray nis(m);
  py::array_t<std::int32_t> nis_dof(m);
  double* pp = position.mutable_data();
  double* vp = velocity.mutable_data();
  double* qp = q.mutable_data();
  double* pc = position_cov.mutable_data();
  double* ac = attitude_cov.mutable_data();
  bool* vv = valid.mutable_data();
  std::int64_t* tp = out_t.mutable_data();
  std::int8_t* op = outcome.mutable_data();
  double* np = nis.mutable_data();
  std::int32_t* dp = nis_dof.mutable_data();
  for (py::ssize_t j = 0; j < m; ++j) {
    op[j] = -1;  // never applied (available after the last increment)
    np[j] = std::numeric_limits<double>::quiet_NaN();
    dp[j] = 0;
  }
  {
    py::gil_scoped_release release;
    filter->reset(start);
    py::ssize_t next = 0;
    const auto apply_due = [&](std::int64_t now) {
      while (next < m && available.data()[next] <= now) {
        TipPositionMeasurement z;
        z.t_ns = meas_t.data()[next];
        z.position_n = Vec3(meas_position.data()[3 * next], meas_position.data()[3 * next + 1],
                            meas_position.data()[3 * next + 2]);
        z.covariance = covariance->at(next);
        const UpdateOutcome o = filter->update_tip_position(z);
        op[next] = static_cast<std::int8_t>(o);
        np[next] = filter->last_nis();
        dp[next] = filter->last_nis_dof();
        ++next;
      }
    };
    apply_due(start.t_ns);
    for (py::ssize_t i = 0; i < n; ++i) {
      ImuIncrement inc;
      inc.t_ns = t_ns.data()[i];
      inc.dt = dt.ndim() == 0 ? *dt.data() : dt.data()[i];
      inc.delta_theta = Vec3(dtheta.data()[3 * i], dtheta.data()[3 * i + 1], dtheta.data()[3 * i + 2]);
      inc.delta_velocity = Vec3(dvel.data()[3 * i], dvel.data()[3 * i + 1], dvel.data()[3 * i + 2]);
      filter->propagate(inc);
      apply_due(inc.t_ns);
      const TipEstimate e = filter->estimate();
      tp[i] = e.t_ns;
      for (int j = 0; j < 3; ++j) {
        pp[3 * i + j] = e.tip_position_n[j];
        vp[3 * i + j] = e.tip_velocity_n[j];
      }
      qp[4 * i] = e.q_nb.w();
      qp[4 * i + 1] = e.q_nb.x();
      qp[4 * i + 2] = e.q_nb.y();
      qp[4 * i + 3] = e.q_nb.z();
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) {
          pc[9 * i + 3 * r + c] = e.tip_position_covariance(r, c);
          ac[9 * i + 3 * r + c] = e.attitude_covariance(r, c);
        }
      }
      vv[i] = e.valid;
    }
  }
  py::dict out;
  out["t_ns"] = out_t;
  out["tip_position"] = position;
  out["tip_velocity"] = velocity;
  out["q_nb"] = q;
  out["tip_position_covariance"] = position_cov;
  out["attitude_covariance"] = attitude_cov;
  out["valid"] = valid;
  out["update_outcome"] = outcome;
  out["nis"] = nis;
  out["nis_dof"] = nis_dof;
  out["filter"] = filter->name();
  return out;
}

/// Step-by-step access (a station loop): one filter built by name.
class TipFilterRunner {
 public:
  TipFilterRunner(const std::string& name, const TipFilterSettings& settings) : filter_(make_filter(name, settings)) {}
  std::string name() const { return filter_->name(); }
  void reset(const py::dict& initial) { filter_->reset(initial_from_dict(initial)); }
  void propagate(std::int64_t t_ns, double dt, const py::handle& dtheta, const py::handle& dvel) {
    if (!(dt > 0.0)) throw py::value_error("dt must be positive");
    filter_->propagate(ImuIncrement{t_ns, dt, vec3_of(dtheta, "dtheta"), vec3_of(dvel, "dvel"), 25.0});
  }
  std::string update_tip_position(std::int64_t t_ns, const py::handle& position, const Mat3& covariance) {
    TipPositionMeasurement z;
    z.t_ns = t_ns;
    z.position_n = vec3_of(position, "position");
    z.covariance = covariance;
    return outcome_name(filter_->update_tip_position(z));
  }
  py::dict estimate() const { return estimate_to_dict(filter_->estimate()); }
  double last_nis() const { return filter_->last_nis(); }
  int last_nis_dof() const { return filter_->last_nis_dof(); }

 private:
  std::unique_ptr<TipFilter> filter_;
};

}  // namespace

void bind_fusion_thesis(py::module_& m) {
  py::enum_<ThesisPropagation>(m, "ThesisPropagation", "Mean propagation of the thesis filters")
      .value("first_order", ThesisPropagation::kFirstOrder, "thesis eq. 4.12 as printed")
      .value("strapdown", ThesisPropagation::kStrapdown, "eq. 2.50 integrated exactly (core/nav TipNavigator)");
  py::enum_<VisionVelocityEpoch>(m, "VisionVelocityEpoch", "Epoch of the velocity differentiated from vision")
      .value("latest_frame", VisionVelocityEpoch::kLatestFrame, "eq. 4.4 as written")
      .value("midpoint", VisionVelocityEpoch::kMidpoint, "between the two frames");
  py::enum_<ContinuousNoise>(m, "ContinuousNoise", "continuous mode: noise of the held frame per IMU step")
      .value("continuous_time", ContinuousNoise::kContinuousTime, "S·T_v/T_i, T_v/T_i times (one frame's information)")
      .value("frame_noise", ContinuousNoise::kFrameNoise, "S at every step (the frame counts many times)");
  py::enum_<VisionOnlyModel>(m, "VisionOnlyModel", "vision-only output between frames")
      .value("hold", VisionOnlyModel::kHold)
      .value("constant_velocity", VisionOnlyModel::kConstantVelocity);

  py::class_<TipFilterSettings>(m, "TipFilterSettings",
                                "Settings of every tool-tip filter (core/fusion/filter_factory.hpp). Set the noise "
                                "with set_imu_noise(model) or set_noise_densities(...).")
      .def(py::init<>())
      .def_readwrite("lever_arm_b", &TipFilterSettings::lever_arm_b)
      .def_readwrite("strapdown", &TipFilterSettings::strapdown)
      .def(
          "set_imu_noise",
          [](TipFilterSettings& s, const imu::ImuErrorModel& model) {
            s.imu_noise = model.noise_densities();
            s.gyro_range_rad_s = model.spec().gyro.range;
            s.accel_range_m_s2 = model.spec().accel.range;
          },
          py::arg("model"), "noise densities and sensor ranges from an ImuErrorModel (what the filter assumes of the IMU)")
      .def_readwrite("gyro_range_rad_s", &TipFilterSettings::gyro_range_rad_s)
      .def_readwrite("accel_range_m_s2", &TipFilterSettings::accel_range_m_s2)
      .def(
          "set_noise_densities",
          [](TipFilterSettings& s, double gyro_white, double accel_white, double gyro_bias_sigma, double accel_bias_sigma) {
            s.imu_noise.gyro.white_noise_density = gyro_white;
            s.imu_noise.accel.white_noise_density = accel_white;
            s.imu_noise.gyro.bias_instability_sigma = gyro_bias_sigma;
            s.imu_noise.accel.bias_instability_sigma = accel_bias_sigma;
          },
          py::arg("gyro_white"), py::arg("accel_white"), py::arg("gyro_bias_sigma") = 0.0,
          py::arg("accel_bias_sigma") = 0.0,
          "continuous white densities (rad/s/√Hz, m/s²/√Hz) and stationary bias σ (rad/s, m/s²)")
      .def_property_readonly(
          "thesis_noise",
          [](const TipFilterSettings& s) {
            try {
              const ThesisNoise n = thesis_noise_from_imu(s.imu_noise, s.thesis_noise_inflation);
              py::dict d;
              d["gyro_density"] = n.gyro_density;
              d["accel_density"] = n.accel_density;
              return d;
            } catch (const std::invalid_argument& error) {
              throw py::value_error(error.what());
            }
          },
          "the η densities the thesis filters use (bias folded in, filter_factory.hpp)")
      .def_property(
          "bias_horizon_s", [](const TipFilterSettings& s) { return s.thesis_noise_inflation.bias_horizon_s; },
          [](TipFilterSettings& s, double v) { s.thesis_noise_inflation.bias_horizon_s = v; })
      .def_property(
          "extra_gyro_bias_sigma", [](const TipFilterSettings& s) { return s.thesis_noise_inflation.extra_gyro_bias_sigma; },
          [](TipFilterSettings& s, double v) { s.thesis_noise_inflation.extra_gyro_bias_sigma = v; })
      .def_property(
          "extra_accel_bias_sigma", [](const TipFilterSettings& s) { return s.thesis_noise_inflation.extra_accel_bias_sigma; },
          [](TipFilterSettings& s, double v) { s.thesis_noise_inflation.extra_accel_bias_sigma = v; })
      .def_readwrite("thesis_propagation", &TipFilterSettings::thesis_propagation)
      .def_property(
          "vision_velocity", [](const TipFilterSettings& s) { return s.vision_velocity.enabled; },
          [](TipFilterSettings& s, bool v) { s.vision_velocity.enabled = v; }, "eq. 4.4: measure v as well as r")
      .def_property(
          "velocity_epoch", [](const TipFilterSettings& s) { return s.vision_velocity.epoch; },
          [](TipFilterSettings& s, VisionVelocityEpoch v) { s.vision_velocity.epoch = v; })
      .def_property(
          "velocity_model_sigma_m_s", [](const TipFilterSettings& s) { return s.vision_velocity.model_sigma_m_s; },
          [](TipFilterSettings& s, double v) { s.vision_velocity.model_sigma_m_s = v; })
      .def_property(
          "velocity_max_baseline_s", [](const TipFilterSettings& s) { return s.vision_velocity.max_baseline_s; },
          [](TipFilterSettings& s, double v) { s.vision_velocity.max_baseline_s = v; })
      .def_readwrite("align_measurement_time", &TipFilterSettings::align_measurement_time)
      .def_readwrite("gate_nis_threshold", &TipFilterSettings::gate_nis_threshold)
      .def_readwrite("continuous_noise", &TipFilterSettings::continuous_noise)
      .def_readwrite("continuous_hold_limit_s", &TipFilterSettings::continuous_hold_limit_s)
      .def_readwrite("modified_measurement_noise_factor", &TipFilterSettings::modified_measurement_noise_factor)
      .def_readwrite("modified_velocity_noise_factor", &TipFilterSettings::modified_velocity_noise_factor)
      .def_property(
          "vision_only_model", [](const TipFilterSettings& s) { return s.vision_only.model; },
          [](TipFilterSettings& s, VisionOnlyModel v) { s.vision_only.model = v; })
      .def_property(
          "vision_only_max_baseline_s", [](const TipFilterSettings& s) { return s.vision_only.max_baseline_s; },
          [](TipFilterSettings& s, double v) { s.vision_only.max_baseline_s = v; });

  m.def("tip_filter_names", [] { return TipFilterFactory().names(); }, "Names accepted by run_tip_filter.");

  m.def("run_tip_filter", &run_tip_filter, py::arg("name"), py::arg("settings"), py::arg("initial"),
        py::arg("dtheta"), py::arg("dvel"), py::arg("dt"), py::arg("t_ns"), py::arg("meas_t_ns"),
        py::arg("meas_position"), py::arg("meas_covariance"), py::arg("meas_available_t_ns") = py::none(),
        "Run a filter over N IMU increments (N×3 dtheta rad, N×3 dvel m/s, dt s (scalar or N), t_ns int64) and M "
        "tip measurements (meas_t_ns int64 exposure time, M×3 position m, covariance M×3×3 / 3×3 / M×3 diagonal "
        "m²). A measurement is applied right after the first increment with t_ns ≥ its availability time "
        "(meas_available_t_ns, default meas_t_ns; must not decrease). initial: dict with tip_position, q_nb "
        "[w,x,y,z] and optionally t_ns, tip_velocity, omega_b, position_sigma_m, velocity_sigma_m_s, "
        "attitude_sigma_rad. Returns a dict: per increment t_ns, tip_position, tip_velocity, q_nb, "
        "tip_position_covariance, attitude_covariance (N×3×3, NaN where a filter has none), valid; per "
        "measurement update_outcome (0 accepted, 1 rejected by the gate, 2 ignored, -1 never applied), nis, "
        "nis_dof; filter (its name).");

  py::class_<TipFilterRunner>(m, "TipFilterRunner", "One tool-tip filter, driven step by step.")
      .def(py::init<const std::string&, const TipFilterSettings&>(), py::arg("name"), py::arg("settings"))
      .def_property_readonly("name", &TipFilterRunner::name)
      .def("reset", &TipFilterRunner::reset, py::arg("initial"))
      .def("propagate", &TipFilterRunner::propagate, py::arg("t_ns"), py::arg("dt"), py::arg("dtheta"), py::arg("dvel"))
      .def("update_tip_position", &TipFilterRunner::update_tip_position, py::arg("t_ns"), py::arg("position"),
           py::arg("covariance"), "returns 'accepted', 'rejected' or 'ignored'")
      .def("estimate", &TipFilterRunner::estimate)
      .def_property_readonly("last_nis", &TipFilterRunner::last_nis)
      .def_property_readonly("last_nis_dof", &TipFilterRunner::last_nis_dof);
}
