// Python bindings of core/sim: trajectories (vectorized tip_states) and the exact IMU synthesizer
// (vectorized increments and truth at the sample epochs). Quaternions are exposed as [w, x, y, z].
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "numpy_arrays.hpp"
#include "tiptrack/sim/imu_synthesizer.hpp"
#include "tiptrack/sim/rigid_body.hpp"
#include "tiptrack/sim/trajectory.hpp"

#include <functional>
#include <memory>

namespace py = pybind11;
using namespace tiptrack;
using namespace tiptrack::sim;
using namespace tiptrack::bindings;

namespace {

/// Vectorized kinematic states: evaluate `state_at(i)` for i < n with the GIL released, into a dict of
/// arrays position/velocity/acceleration (n×3), q_nb (n×4, [w,x,y,z]), omega_b, omega_dot_b (n×3).
py::dict states_to_dict(py::ssize_t n, const std::function<KinematicState(py::ssize_t)>& state_at,
                        const std::string& prefix = "") {
  DoubleArray position = matrix(n, 3), velocity = matrix(n, 3), acceleration = matrix(n, 3), q_nb = matrix(n, 4),
              omega = matrix(n, 3), omega_dot = matrix(n, 3);
  double* p = position.mutable_data();
  double* v = velocity.mutable_data();
  double* a = acceleration.mutable_data();
  double* q = q_nb.mutable_data();
  double* w = omega.mutable_data();
  double* wd = omega_dot.mutable_data();
  {
    py::gil_scoped_release release;
    for (py::ssize_t i = 0; i < n; ++i) {
      const KinematicState s = state_at(i);
      for (int j = 0; j < 3; ++j) {
        p[3 * i + j] = s.position[j];
        v[3 * i + j] = s.velocity[j];
        a[3 * i + j] = s.acceleration[j];
        w[3 * i + j] = s.omega_b[j];
        wd[3 * i + j] = s.omega_dot_b[j];
      }
      q[4 * i] = s.q_nb.w();
      q[4 * i + 1] = s.q_nb.x();
      q[4 * i + 2] = s.q_nb.y();
      q[4 * i + 3] = s.q_nb.z();
    }
  }
  py::dict out;
  out[py::str(prefix + "position")] = position;
  out[py::str(prefix + "velocity")] = velocity;
  out[py::str(prefix + "acceleration")] = acceleration;
  out[py::str(prefix + "q_nb")] = q_nb;
  out[py::str(prefix + "omega_b")] = omega;
  out[py::str(prefix + "omega_dot_b")] = omega_dot;
  return out;
}

DoubleArray one_dimensional(const py::array& t) {
  DoubleArray times = DoubleArray::ensure(t);
  if (!times || times.ndim() != 1) throw py::value_error("t must be a one-dimensional array of times (s)");
  return times;
}

TrajectoryOptions options_from_kwargs(const py::kwargs& kwargs) {
  TrajectoryOptions options;
  py::object handle = py::cast(&options, py::return_value_policy::reference);
  for (const auto& item : kwargs) {
    const std::string key = py::str(item.first);
    if (!py::hasattr(handle, key.c_str()) || key.rfind("_", 0) == 0) {
      throw py::key_error("unknown trajectory option '" + key + "'");
    }
    handle.attr(key.c_str()) = item.second;
  }
  return options;
}

}  // namespace

void bind_sim(py::module_& m) {
  py::class_<TrajectoryOptions>(m, "TrajectoryOptions",
                                "Options of every trajectory, SI units (rad, rad/s, Hz, m, s); see trajectory.hpp.")
      .def(py::init<>())
      .def_readwrite("duration_s", &TrajectoryOptions::duration_s)
      .def_readwrite("seed", &TrajectoryOptions::seed)
      .def_readwrite("origin_n", &TrajectoryOptions::origin_n)
      .def_readwrite("initial_euler_rad", &TrajectoryOptions::initial_euler_rad)
      .def_readwrite("tip_offset_b", &TrajectoryOptions::tip_offset_b)
      .def_readwrite("pivot_amplitude_rad", &TrajectoryOptions::pivot_amplitude_rad)
      .def_readwrite("pivot_frequency_hz", &TrajectoryOptions::pivot_frequency_hz)
      .def_readwrite("coning_half_angle_rad", &TrajectoryOptions::coning_half_angle_rad)
      .def_readwrite("coning_frequency_hz", &TrajectoryOptions::coning_frequency_hz)
      .def_readwrite("path_extent_m", &TrajectoryOptions::path_extent_m)
      .def_readwrite("path_period_s", &TrajectoryOptions::path_period_s)
      .def_readwrite("path_tilt_rad", &TrajectoryOptions::path_tilt_rad)
      .def_readwrite("path_attitude_variation_rad", &TrajectoryOptions::path_attitude_variation_rad)
      .def_readwrite("hand_position_amplitude_m", &TrajectoryOptions::hand_position_amplitude_m)
      .def_readwrite("hand_attitude_amplitude_rad", &TrajectoryOptions::hand_attitude_amplitude_rad)
      .def_readwrite("hand_min_frequency_hz", &TrajectoryOptions::hand_min_frequency_hz)
      .def_readwrite("hand_max_frequency_hz", &TrajectoryOptions::hand_max_frequency_hz)
      .def_readwrite("hand_components", &TrajectoryOptions::hand_components)
      .def_readwrite("tremor_position_amplitude_m", &TrajectoryOptions::tremor_position_amplitude_m)
      .def_readwrite("tremor_attitude_amplitude_rad", &TrajectoryOptions::tremor_attitude_amplitude_rad)
      .def_readwrite("tremor_min_frequency_hz", &TrajectoryOptions::tremor_min_frequency_hz)
      .def_readwrite("tremor_max_frequency_hz", &TrajectoryOptions::tremor_max_frequency_hz)
      .def_readwrite("tremor_components", &TrajectoryOptions::tremor_components)
      .def_readwrite("turntable_axis_b", &TrajectoryOptions::turntable_axis_b)
      .def_readwrite("turntable_rate_rad_s", &TrajectoryOptions::turntable_rate_rad_s)
      .def_readwrite("turntable_step_rates_rad_s", &TrajectoryOptions::turntable_step_rates_rad_s)
      .def_readwrite("turntable_positions_euler_rad", &TrajectoryOptions::turntable_positions_euler_rad)
      .def_readwrite("turntable_dwell_s", &TrajectoryOptions::turntable_dwell_s)
      .def_readwrite("turntable_transition_s", &TrajectoryOptions::turntable_transition_s);

  m.def("trajectory_names", &trajectory_names, "Names accepted by Trajectory(name, ...).");

  py::class_<Trajectory, std::shared_ptr<Trajectory>>(m, "Trajectory",
                                                      "A time-continuous tool trajectory with exact derivatives.")
      .def(py::init([](const std::string& name, const py::kwargs& kwargs) {
             const TrajectoryOptions options = options_from_kwargs(kwargs);
             return as_value_error([&] { return std::shared_ptr<Trajectory>(make_trajectory(name, options)); });
           }),
           py::arg("name"),
           "Trajectory(name, **options): options are TrajectoryOptions fields (SI); unknown names raise "
           "ValueError, unknown options KeyError.")
      .def_static(
          "from_options",
          [](const std::string& name, const TrajectoryOptions& options) {
            return as_value_error([&] { return std::shared_ptr<Trajectory>(make_trajectory(name, options)); });
          },
          py::arg("name"), py::arg("options"))
      .def_property_readonly("name", &Trajectory::name)
      .def(
          "tip_states",
          [](const Trajectory& self, const py::array& t) {
            const DoubleArray times = one_dimensional(t);
            const double* tp = times.data();
            return states_to_dict(times.shape(0), [&](py::ssize_t i) { return self.tip_state(tp[i]); });
          },
          py::arg("t"),
          "Tip kinematics at the times t (s): dict of position, velocity, acceleration (N×3, NED), q_nb (N×4, "
          "[w,x,y,z]), omega_b, omega_dot_b (N×3, body).")
      .def(
          "imu_states",
          [](const Trajectory& self, const py::array& t, const Vec3& tip_offset_b) {
            const DoubleArray times = one_dimensional(t);
            const double* tp = times.data();
            return states_to_dict(times.shape(0),
                                  [&](py::ssize_t i) { return imu_point_state(self.tip_state(tp[i]), tip_offset_b); });
          },
          py::arg("t"), py::arg("tip_offset_b") = Vec3(0.0, 0.0, 0.15),
          "Kinematics of the IMU origin, the tip being at tip_offset_b from it in body axes.");

  py::class_<SynthesisConfig>(m, "SynthesisConfig")
      .def(py::init<>())
      .def_readwrite("rate_hz", &SynthesisConfig::rate_hz)
      .def_readwrite("tip_offset_b", &SynthesisConfig::tip_offset_b)
      .def_readwrite("gravity_n", &SynthesisConfig::gravity_n)
      .def_readwrite("earth_rate", &SynthesisConfig::earth_rate)
      .def_readwrite("latitude_rad", &SynthesisConfig::latitude_rad)
      .def_readwrite("jitter_sigma_s", &SynthesisConfig::jitter_sigma_s)
      .def_readwrite("seed", &SynthesisConfig::seed)
      .def_readwrite("quadrature_subintervals", &SynthesisConfig::quadrature_subintervals);

  py::class_<ImuSynthesizer>(m, "ImuSynthesizer", "Exact Δθ/Δv of an ideal IMU at the tool's IMU point.")
      .def(py::init([](std::shared_ptr<Trajectory> trajectory, double rate_hz, const Vec3& tip_offset_b,
                       const Vec3& gravity_n, bool earth_rate, double latitude_rad, double jitter_sigma_s,
                       std::uint64_t seed, int quadrature_subintervals) {
             SynthesisConfig config;
             config.rate_hz = rate_hz;
             config.tip_offset_b = tip_offset_b;
             config.gravity_n = gravity_n;
             config.earth_rate = earth_rate;
             config.latitude_rad = latitude_rad;
             config.jitter_sigma_s = jitter_sigma_s;
             config.seed = seed;
             config.quadrature_subintervals = quadrature_subintervals;
             return as_value_error([&] { return std::make_unique<ImuSynthesizer>(std::move(trajectory), config); });
           }),
           py::arg("trajectory"), py::arg("rate_hz") = 100.0, py::arg("tip_offset_b") = Vec3(0.0, 0.0, 0.15),
           py::arg("gravity_n") = Vec3(0.0, 0.0, kStandardGravity), py::arg("earth_rate") = false,
           py::arg("latitude_rad") = 0.0, py::arg("jitter_sigma_s") = 0.0, py::arg("seed") = 1,
           py::arg("quadrature_subintervals") = 2)
      .def_property_readonly("config", &ImuSynthesizer::config)
      .def(
          "increments",
          [](const ImuSynthesizer& self, std::int64_t k0, py::ssize_t n) {
            if (n < 0) throw py::value_error("n must not be negative");
            DoubleArray t(n), dt(n), dtheta = matrix(n, 3), dvel = matrix(n, 3);
            py::array_t<std::int64_t> t_ns(n);
            double* tp = t.mutable_data();
            double* dtp = dt.mutable_data();
            double* thp = dtheta.mutable_data();
            double* dvp = dvel.mutable_data();
            std::int64_t* nsp = t_ns.mutable_data();
            {
              py::gil_scoped_release release;
              for (py::ssize_t i = 0; i < n; ++i) {
                const std::int64_t k = k0 + i;
                const ImuIncrement inc = self.increment(k);
                tp[i] = self.sample_time(k);
                nsp[i] = inc.t_ns;
                dtp[i] = inc.dt;
                for (int j = 0; j < 3; ++j) {
                  thp[3 * i + j] = inc.delta_theta[j];
                  dvp[3 * i + j] = inc.delta_velocity[j];
                }
              }
            }
            py::dict out;
            out["t"] = t;
            out["t_ns"] = t_ns;
            out["dt"] = dt;
            out["dtheta"] = dtheta;
            out["dvel"] = dvel;
            return out;
          },
          py::arg("k0"), py::arg("n"),
          "Exact increments of samples k0 … k0+n−1: dict t (s, nominal k/rate), t_ns (int64), dt (s), dtheta "
          "(N×3, rad), dvel (N×3, m/s). Sample k covers (t_{k−1}, t_k].")
      .def(
          "truth",
          [](const ImuSynthesizer& self, std::int64_t k0, py::ssize_t n) {
            if (n < 0) throw py::value_error("n must not be negative");
            py::dict out = states_to_dict(n, [&](py::ssize_t i) { return self.tip_truth(self.sample_time(k0 + i)); },
                                          "tip_");
            py::dict imu = states_to_dict(n, [&](py::ssize_t i) { return self.imu_truth(self.sample_time(k0 + i)); },
                                          "imu_");
            for (const auto& item : imu) out[item.first] = item.second;
            return out;
          },
          py::arg("k0"), py::arg("n"),
          "Truth at the nominal sample epochs t_k: tip_* and imu_* position/velocity/acceleration/q_nb/omega_b/"
          "omega_dot_b arrays.")
      .def(
          "tip_states",
          [](const ImuSynthesizer& self, const py::array& t) {
            const DoubleArray times = one_dimensional(t);
            const double* tp = times.data();
            return states_to_dict(times.shape(0), [&](py::ssize_t i) { return self.tip_truth(tp[i]); });
          },
          py::arg("t"))
      .def(
          "imu_states",
          [](const ImuSynthesizer& self, const py::array& t) {
            const DoubleArray times = one_dimensional(t);
            const double* tp = times.data();
            return states_to_dict(times.shape(0), [&](py::ssize_t i) { return self.imu_truth(tp[i]); });
          },
          py::arg("t"))
      .def("sample_time_ns", &ImuSynthesizer::sample_time_ns, py::arg("k"))
      .def("sampling_instant", &ImuSynthesizer::sampling_instant, py::arg("k"));
}
