// Python bindings of the IMU model (tiptrack._core): spec loading, unit draws, the error model (vectorised
// over samples) and the overlapping Allan deviation. numpy in and out; SI units.
#include "tiptrack/imu/allan.hpp"
#include "tiptrack/imu/imu_error_model.hpp"

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>

namespace py = pybind11;
using namespace tiptrack;
using namespace tiptrack::imu;

namespace {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

py::dict triad_spec_dict(const TriadSpec& t) {
  py::dict d;
  d["range"] = t.range;
  d["resolution_bits"] = t.resolution_bits;
  d["bandwidth_hz"] = t.bandwidth_hz;
  d["white_noise_density"] = t.white_noise.value;
  d["bias_instability"] = t.bias_instability;
  d["bias_instability_tau_min"] = t.bias_instability_tau_min;
  d["bias_instability_tau_max"] = t.bias_instability_tau_max;
  d["bias_instability_processes"] = t.bias_instability_processes;
  d["gauss_markov_sigma"] = t.gauss_markov_sigma.value;
  d["gauss_markov_tau"] = t.gauss_markov_tau;
  d["rate_random_walk"] = t.rate_random_walk.value;
  d["turn_on_bias_sigma"] = t.turn_on_bias_sigma;
  d["scale_factor_sigma"] = t.scale_factor_sigma;
  d["nonlinearity_fraction_fs"] = t.nonlinearity_fraction_fs;
  d["asymmetry_sigma"] = t.asymmetry_sigma;
  d["non_orthogonality_sigma"] = t.non_orthogonality_sigma;
  d["mounting_sigma"] = t.mounting_sigma;
  d["bias_temperature_sigma"] = t.bias_temperature_sigma;
  d["scale_factor_temperature_sigma"] = t.scale_factor_temperature_sigma;
  d["bias_hysteresis_sigma"] = t.bias_hysteresis_sigma;
  return d;
}

py::dict spec_dict(const ImuSpec& s) {
  py::dict d;
  d["name"] = s.name;
  d["source_path"] = s.source_path;
  d["sample_rate_hz"] = s.sample_rate_hz;
  d["sample_jitter_sigma_s"] = s.sample_jitter_sigma_s;
  d["reference_temperature_c"] = s.reference_temperature_c;
  d["thermal_lag_time_constant_s"] = s.thermal_lag_time_constant_s;
  d["g_sensitivity_sigma"] = s.g_sensitivity_sigma;
  d["gyro"] = triad_spec_dict(s.gyro);
  d["accel"] = triad_spec_dict(s.accel);
  return d;
}

py::dict triad_parameters_dict(const TriadParameters& p) {
  py::dict d;
  d["turn_on_bias"] = p.turn_on_bias;
  d["scale_factor"] = p.scale_factor;
  d["asymmetry"] = p.asymmetry;
  d["nonlinearity"] = p.nonlinearity;
  d["non_orthogonality"] = p.non_orthogonality;
  d["mounting"] = p.mounting;
  d["bias_temperature"] = p.bias_temperature;
  d["scale_factor_temperature"] = p.scale_factor_temperature;
  d["bias_hysteresis"] = p.bias_hysteresis;
  return d;
}

// The inverse of triad_parameters_dict: every key required, each of its shape, so that a calibration file
// that lost or reshaped a field is refused with the field's name instead of loading a half-default unit.
template <typename Fixed>
Fixed fixed_field(const py::dict& d, const std::string& where, const char* key) {
  if (!d.contains(key)) throw py::key_error(where + "." + key + " is missing");
  try {
    return d[key].cast<Fixed>();
  } catch (const py::cast_error&) {
    throw py::value_error(where + "." + key + " must be a " + std::to_string(Fixed::RowsAtCompileTime) + "x" +
                          std::to_string(Fixed::ColsAtCompileTime) + " array of numbers, got " +
                          py::repr(d[key]).cast<std::string>());
  }
}

TriadParameters triad_parameters_from_dict(const py::dict& d, const std::string& where) {
  TriadParameters p;
  p.turn_on_bias = fixed_field<Vec3>(d, where, "turn_on_bias");
  p.scale_factor = fixed_field<Vec3>(d, where, "scale_factor");
  p.asymmetry = fixed_field<Vec3>(d, where, "asymmetry");
  p.nonlinearity = fixed_field<Vec3>(d, where, "nonlinearity");
  p.non_orthogonality = fixed_field<Mat3>(d, where, "non_orthogonality");
  p.mounting = fixed_field<Vec3>(d, where, "mounting");
  p.bias_temperature = fixed_field<ThermalCoefficients>(d, where, "bias_temperature");
  p.scale_factor_temperature = fixed_field<ThermalCoefficients>(d, where, "scale_factor_temperature");
  p.bias_hysteresis = fixed_field<Vec3>(d, where, "bias_hysteresis");
  if (p.non_orthogonality.diagonal().cwiseAbs().maxCoeff() != 0.0) {
    throw py::value_error(where + ".non_orthogonality must have a zero diagonal (the scale factors are separate)");
  }
  return p;
}

py::dict sub_dict(const py::dict& d, const char* key) {
  if (!d.contains(key)) throw py::key_error(std::string(key) + " is missing");
  if (!py::isinstance<py::dict>(d[key])) throw py::value_error(std::string(key) + " must be a mapping");
  return d[key].cast<py::dict>();
}

py::dict triad_noise_dict(const TriadNoiseDensities& n) {
  py::dict d;
  d["white_noise_density"] = n.white_noise_density;
  d["bias_instability"] = n.bias_instability;
  d["bias_instability_sigma"] = n.bias_instability_sigma;
  d["bias_correlation_time_s"] = n.bias_correlation_time_s;
  d["rate_random_walk"] = n.rate_random_walk;
  return d;
}

void check_rows(const char* name, Eigen::Index rows, Eigen::Index expected) {
  if (rows != expected) {
    throw py::value_error(std::string(name) + " must have as many rows as dtheta (" + std::to_string(expected) +
                          "), got " + std::to_string(rows));
  }
}

}  // namespace

void bind_imu(py::module_& m) {
  py::register_exception<SpecError>(m, "SpecError", PyExc_ValueError);

  py::class_<TriadSpec>(m, "TriadSpec", "One triad's part of an ImuSpec (SI).")
      .def_readonly("range", &TriadSpec::range)
      .def_readonly("resolution_bits", &TriadSpec::resolution_bits)
      .def_readonly("bandwidth_hz", &TriadSpec::bandwidth_hz)
      .def_property_readonly("white_noise_density", [](const TriadSpec& t) { return t.white_noise.value; })
      .def_readonly("bias_instability", &TriadSpec::bias_instability)
      .def_readonly("bias_instability_tau_min", &TriadSpec::bias_instability_tau_min)
      .def_readonly("bias_instability_tau_max", &TriadSpec::bias_instability_tau_max)
      .def_readonly("bias_instability_processes", &TriadSpec::bias_instability_processes)
      .def_property_readonly("gauss_markov_sigma", [](const TriadSpec& t) { return t.gauss_markov_sigma.value; })
      .def_readonly("gauss_markov_tau", &TriadSpec::gauss_markov_tau)
      .def_property_readonly("rate_random_walk", [](const TriadSpec& t) { return t.rate_random_walk.value; })
      .def("to_dict", &triad_spec_dict);

  py::class_<ImuSpec>(m, "ImuSpec", "An IMU parameter set loaded from YAML, in SI units.")
      .def_static("load", &load_imu_spec, py::arg("yaml_path"), "Load and validate a YAML parameter set.")
      .def_readonly("name", &ImuSpec::name)
      .def_readonly("source_path", &ImuSpec::source_path)
      .def_readonly("sample_rate_hz", &ImuSpec::sample_rate_hz)
      .def_readonly("sample_jitter_sigma_s", &ImuSpec::sample_jitter_sigma_s)
      .def_readonly("reference_temperature_c", &ImuSpec::reference_temperature_c)
      .def_readonly("thermal_lag_time_constant_s", &ImuSpec::thermal_lag_time_constant_s)
      .def_readonly("g_sensitivity_sigma", &ImuSpec::g_sensitivity_sigma)
      .def_readonly("gyro", &ImuSpec::gyro)
      .def_readonly("accel", &ImuSpec::accel)
      .def("to_dict", &spec_dict)
      .def("__repr__", [](const ImuSpec& s) { return "<ImuSpec '" + s.name + "' from " + s.source_path + ">"; });
  m.def("load_imu_spec", &load_imu_spec, py::arg("yaml_path"));

  py::class_<ImuParameters>(m, "ImuParameters", "One unit's deterministic errors (SI).")
      .def_static("draw", &draw_imu_parameters, py::arg("spec"), py::arg("seed"))
      .def_static("ideal", &ImuParameters::ideal)
      .def_property_readonly("g_sensitivity", [](const ImuParameters& p) { return p.g_sensitivity; })
      .def("to_dict", [](const ImuParameters& p) {
        py::dict d;
        d["gyro"] = triad_parameters_dict(p.gyro);
        d["accel"] = triad_parameters_dict(p.accel);
        d["g_sensitivity"] = p.g_sensitivity;
        return d;
      })
      .def_static(
          "from_dict",
          [](const py::dict& d) {
            ImuParameters p;
            p.gyro = triad_parameters_from_dict(sub_dict(d, "gyro"), "gyro");
            p.accel = triad_parameters_from_dict(sub_dict(d, "accel"), "accel");
            p.g_sensitivity = fixed_field<Mat3>(d, "imu", "g_sensitivity");
            return p;
          },
          py::arg("parameters"),
          "The inverse of to_dict (every field required, with its shape; KeyError/ValueError name the field).");
  m.def("draw_imu_parameters", &draw_imu_parameters, py::arg("spec"), py::arg("seed"));

  py::class_<ErrorSwitches>(m, "ErrorSwitches", "Which error groups the model applies (all on by default).")
      .def(py::init([](bool white_noise, bool bias_drift, bool deterministic, bool thermal, bool quantization,
                       bool saturation, bool bandwidth) {
             return ErrorSwitches{white_noise, bias_drift, deterministic, thermal, quantization, saturation,
                                  bandwidth};
           }),
           py::kw_only(), py::arg("white_noise") = true, py::arg("bias_drift") = true,
           py::arg("deterministic") = true, py::arg("thermal") = true, py::arg("quantization") = true,
           py::arg("saturation") = true, py::arg("bandwidth") = true)
      .def_static("all_on", &ErrorSwitches::all_on)
      .def_static("all_off", &ErrorSwitches::all_off)
      .def_readwrite("white_noise", &ErrorSwitches::white_noise)
      .def_readwrite("bias_drift", &ErrorSwitches::bias_drift)
      .def_readwrite("deterministic", &ErrorSwitches::deterministic)
      .def_readwrite("thermal", &ErrorSwitches::thermal)
      .def_readwrite("quantization", &ErrorSwitches::quantization)
      .def_readwrite("saturation", &ErrorSwitches::saturation)
      .def_readwrite("bandwidth", &ErrorSwitches::bandwidth);

  py::class_<ImuErrorModel>(m, "ImuErrorModel",
                            "The IMU measurement model: measure (emulator), correct (calibration), noise densities.")
      .def(py::init<const ImuSpec&, const ImuParameters&, const ErrorSwitches&, std::uint64_t>(), py::arg("spec"),
           py::arg("parameters"), py::arg("switches") = ErrorSwitches::all_on(), py::arg("seed") = 0)
      .def(
          "measure",
          [](ImuErrorModel& model, const Eigen::Ref<const RowMatrix>& dtheta, const Eigen::Ref<const RowMatrix>& dvel,
             const Eigen::Ref<const Eigen::VectorXd>& dt, const Eigen::Ref<const Eigen::VectorXd>& case_temperature_c) {
            const Eigen::Index n = dtheta.rows();
            check_rows("dvel", dvel.rows(), n);
            check_rows("dt", dt.size(), n);
            check_rows("case_temperature_c", case_temperature_c.size(), n);
            RowMatrix out_theta(n, 3), out_vel(n, 3);
            Eigen::VectorXd temperature(n), temperature_rate(n);
            {
              py::gil_scoped_release release;
              ImuIncrement truth;
              for (Eigen::Index i = 0; i < n; ++i) {
                truth.dt = dt[i];
                truth.delta_theta = dtheta.row(i).transpose();
                truth.delta_velocity = dvel.row(i).transpose();
                const ImuIncrement measured = model.measure(truth, case_temperature_c[i]);
                out_theta.row(i) = measured.delta_theta.transpose();
                out_vel.row(i) = measured.delta_velocity.transpose();
                temperature[i] = measured.temperature_c;
                temperature_rate[i] = model.sensor_temperature_rate();
              }
            }
            py::dict d;
            d["dtheta"] = out_theta;
            d["dvel"] = out_vel;
            d["temperature_c"] = temperature;
            d["temperature_rate_c_per_s"] = temperature_rate;
            return d;
          },
          py::arg("dtheta"), py::arg("dvel"), py::arg("dt"), py::arg("case_temperature_c"),
          "Apply the model to N exact increments (N×3 Δθ rad, N×3 Δv m/s, N dt s, N case °C). Returns a dict "
          "of dtheta, dvel, temperature_c (sensor) and temperature_rate_c_per_s.")
      .def(
          "correct",
          [](const ImuErrorModel& model, const Eigen::Ref<const RowMatrix>& dtheta,
             const Eigen::Ref<const RowMatrix>& dvel, const Eigen::Ref<const Eigen::VectorXd>& dt,
             const Eigen::Ref<const Eigen::VectorXd>& temperature_c,
             std::optional<Eigen::VectorXd> temperature_rate_c_per_s) {
            const Eigen::Index n = dtheta.rows();
            check_rows("dvel", dvel.rows(), n);
            check_rows("dt", dt.size(), n);
            check_rows("temperature_c", temperature_c.size(), n);
            if (temperature_rate_c_per_s) check_rows("temperature_rate_c_per_s", temperature_rate_c_per_s->size(), n);
            RowMatrix out_theta(n, 3), out_vel(n, 3);
            {
              py::gil_scoped_release release;
              ImuIncrement measured;
              for (Eigen::Index i = 0; i < n; ++i) {
                measured.dt = dt[i];
                measured.delta_theta = dtheta.row(i).transpose();
                measured.delta_velocity = dvel.row(i).transpose();
                measured.temperature_c = temperature_c[i];
                const double rate = temperature_rate_c_per_s ? (*temperature_rate_c_per_s)[i] : 0.0;
                const ImuIncrement corrected = model.correct(measured, rate);
                out_theta.row(i) = corrected.delta_theta.transpose();
                out_vel.row(i) = corrected.delta_velocity.transpose();
              }
            }
            py::dict d;
            d["dtheta"] = out_theta;
            d["dvel"] = out_vel;
            return d;
          },
          py::arg("dtheta"), py::arg("dvel"), py::arg("dt"), py::arg("temperature_c"),
          py::arg("temperature_rate_c_per_s") = py::none(),
          "Invert the deterministic and thermal model. temperature_rate_c_per_s (sensor °C/s per sample, as "
          "returned by measure) feeds the hysteresis term; omitted = 0.")
      .def("noise_densities",
           [](const ImuErrorModel& model) {
             const ImuNoiseDensities n = model.noise_densities();
             py::dict d;
             d["gyro"] = triad_noise_dict(n.gyro);
             d["accel"] = triad_noise_dict(n.accel);
             return d;
           })
      .def_property_readonly("true_gyro_bias", &ImuErrorModel::true_gyro_bias)
      .def_property_readonly("true_accel_bias", &ImuErrorModel::true_accel_bias)
      .def_property_readonly("sensor_temperature_c", &ImuErrorModel::sensor_temperature_c)
      .def_property_readonly("sensor_temperature_rate", &ImuErrorModel::sensor_temperature_rate)
      .def_property_readonly("parameters", &ImuErrorModel::parameters)
      .def_property_readonly("spec", &ImuErrorModel::spec)
      .def_property_readonly("switches", &ImuErrorModel::switches)
      .def_property_readonly("sample_jitter_sigma", &ImuErrorModel::sample_jitter_sigma);

  m.def(
      "overlapping_allan_deviation",
      [](const Eigen::Ref<const Eigen::MatrixXd>& samples, double sample_rate_hz, int points_per_decade) {
        AllanResult r;
        {
          py::gil_scoped_release release;
          r = overlapping_allan_deviation(samples, sample_rate_hz, points_per_decade);
        }
        py::dict d;
        d["tau"] = r.tau;
        d["cluster_size"] = r.cluster_size;
        d["cluster_count"] = r.cluster_count;
        d["adev"] = r.adev;
        d["adev_error"] = r.adev_error;
        py::list readouts;
        for (const AllanAxisReadout& a : r.readouts) {
          py::dict x;
          x["white_noise_density"] = a.white_noise_density;
          x["bias_instability"] = a.bias_instability;
          x["bias_instability_tau"] = a.bias_instability_tau;
          x["rate_random_walk_resolved"] = a.rate_random_walk_resolved;
          x["rate_random_walk"] = a.rate_random_walk_resolved ? py::cast(a.rate_random_walk) : py::none();
          x["rate_random_walk_tau"] = a.rate_random_walk_resolved ? py::cast(a.rate_random_walk_tau) : py::none();
          readouts.append(x);
        }
        d["readouts"] = readouts;
        return d;
      },
      py::arg("samples"), py::arg("sample_rate_hz"), py::arg("points_per_decade") = 10,
      "Overlapping ADEV of N×k rate/force samples (column-wise). Returns tau, cluster_size, cluster_count, "
      "adev, adev_error (n_tau×k) and per-column readouts (SI).");
}
