// Python bindings of core/nav: the strapdown tip navigator (vectorized run, GIL released), the holder
// alignment, the thesis' band-pass pre-filter and the tip kinematics. Quaternions are [w, x, y, z]; SI units.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "numpy_arrays.hpp"
#include "tiptrack/nav/alignment.hpp"
#include "tiptrack/nav/prefilter.hpp"
#include "tiptrack/nav/strapdown.hpp"
#include "tiptrack/nav/tip_kinematics.hpp"
#include "tiptrack/nav/tip_navigator.hpp"

#include <optional>
#include <string>

namespace py = pybind11;
using namespace tiptrack;
using namespace tiptrack::nav;
using namespace tiptrack::bindings;

namespace {

Quat quat_from_wxyz(const Eigen::Vector4d& q) {
  if (!(q.norm() > 0.0)) throw py::value_error("q must be a non-zero quaternion [w, x, y, z]");
  return Quat(q[0], q[1], q[2], q[3]).normalized();
}

Eigen::Vector4d wxyz(const Quat& q) { return Eigen::Vector4d(q.w(), q.x(), q.y(), q.z()); }

Quat row_quat(const double* p, py::ssize_t i) {
  return Quat(p[4 * i], p[4 * i + 1], p[4 * i + 2], p[4 * i + 3]).normalized();
}

/// Increments i of (dtheta, dvel, dt), with t_ns from the optional array or accumulated from `t0_ns`.
struct IncrementArrays {
  DoubleArray dtheta, dvel, dt;
  std::optional<py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>> t_ns;
  py::ssize_t n = 0;

  IncrementArrays(const py::handle& dtheta_in, const py::handle& dvel_in, const py::handle& dt_in,
                  const py::object& t_ns_in) {
    dtheta = rows_of(dtheta_in, 3, "dtheta");
    n = dtheta.shape(0);
    dvel = rows_of(dvel_in, 3, "dvel");
    if (dvel.shape(0) != n) throw py::value_error("dvel must have as many rows as dtheta");
    DoubleArray dt_array = DoubleArray::ensure(dt_in);
    if (dt_array && dt_array.ndim() == 0) {  // a scalar dt for every sample
      const double value = *dt_array.data();
      dt = DoubleArray(n);
      for (py::ssize_t i = 0; i < n; ++i) dt.mutable_data()[i] = value;
    } else {
      dt = vector_of(dt_in, n, "dt");
    }
    for (py::ssize_t i = 0; i < n; ++i) {
      if (!(dt.data()[i] > 0.0)) throw py::value_error("dt must be positive (sample " + std::to_string(i) + ")");
    }
    if (!t_ns_in.is_none()) {
      t_ns = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>::ensure(t_ns_in);
      if (!*t_ns || t_ns->ndim() != 1 || t_ns->shape(0) != n) {
        throw py::value_error("t_ns must be a one-dimensional integer array of length N");
      }
    }
  }

  ImuIncrement at(py::ssize_t i, std::int64_t previous_t_ns) const {
    ImuIncrement inc;
    inc.dt = dt.data()[i];
    inc.delta_theta = row3(dtheta.data(), i);
    inc.delta_velocity = row3(dvel.data(), i);
    inc.t_ns = t_ns ? t_ns->data()[i] : previous_t_ns + seconds_to_ns(inc.dt);
    return inc;
  }
};

/// The Python-facing navigator: a TipNavigator plus its construction arguments.
class PyStrapdown {
 public:
  PyStrapdown(const Vec3& position, const Vec3& velocity, const Eigen::Vector4d& q_wxyz,
              const StrapdownOptions& options, const Vec3& lever_arm_b, const Vec3& omega_b, std::int64_t t_ns,
              bool at_tip)
      : navigator_(make(position, velocity, q_wxyz, options, lever_arm_b, omega_b, t_ns, at_tip)) {}

  void prime(const py::handle& dtheta, const py::handle& dvel, const py::handle& dt) {
    const IncrementArrays increments(dtheta, dvel, dt, py::none());
    for (py::ssize_t i = 0; i < increments.n; ++i) navigator_.prime(increments.at(i, 0));
  }

  py::dict run(const py::handle& dtheta_in, const py::handle& dvel_in, const py::handle& dt_in,
               const py::object& t_ns_in) {
    const IncrementArrays increments(dtheta_in, dvel_in, dt_in, t_ns_in);
    const py::ssize_t n = increments.n;
    DoubleArray position = matrix(n, 3), velocity = matrix(n, 3), q = matrix(n, 4), tip_position = matrix(n, 3),
                tip_velocity = matrix(n, 3);
    py::array_t<std::int64_t> t_ns(n);
    double* p = position.mutable_data();
    double* v = velocity.mutable_data();
    double* qq = q.mutable_data();
    double* tp = tip_position.mutable_data();
    double* tv = tip_velocity.mutable_data();
    std::int64_t* tn = t_ns.mutable_data();
    {
      py::gil_scoped_release release;
      for (py::ssize_t i = 0; i < n; ++i) {
        const TipState& tip = navigator_.update(increments.at(i, navigator_.imu_state().t_ns));
        const NavState& imu = navigator_.imu_state();
        put3(p, i, imu.position);
        put3(v, i, imu.velocity);
        const Eigen::Vector4d w = wxyz(imu.q_nb);
        for (int j = 0; j < 4; ++j) qq[4 * i + j] = w[j];
        put3(tp, i, tip.position);
        put3(tv, i, tip.velocity);
        tn[i] = imu.t_ns;
      }
    }
    py::dict out;
    out["t_ns"] = t_ns;
    out["position"] = position;
    out["velocity"] = velocity;
    out["q"] = q;
    out["tip_position"] = tip_position;
    out["tip_velocity"] = tip_velocity;
    return out;
  }

  const TipNavigator& navigator() const { return navigator_; }

 private:
  static TipNavigator make(const Vec3& position, const Vec3& velocity, const Eigen::Vector4d& q_wxyz,
                           const StrapdownOptions& options, const Vec3& lever_arm_b, const Vec3& omega_b,
                           std::int64_t t_ns, bool at_tip) {
    const Quat q = quat_from_wxyz(q_wxyz);
    try {
      if (at_tip) return TipNavigator::from_tip(t_ns, position, velocity, q, lever_arm_b, omega_b, options);
      NavState imu;
      imu.t_ns = t_ns;
      imu.position = position;
      imu.velocity = velocity;
      imu.q_nb = q;
      return TipNavigator(imu, lever_arm_b, omega_b, options);
    } catch (const std::invalid_argument& error) {
      throw py::value_error(error.what());
    }
  }

  TipNavigator navigator_;
};

}  // namespace

void bind_nav(py::module_& m) {
  py::enum_<PositionIntegration>(m, "PositionIntegration")
      .value("trapezoid", PositionIntegration::kTrapezoid)
      .value("increment_split", PositionIntegration::kIncrementSplit);

  py::class_<StrapdownOptions>(m, "StrapdownOptions",
                               "Mechanization switches (strapdown.hpp). Defaults: all compensations on, 6 samples, "
                               "Earth rate off, no pre-filter.")
      .def(py::init<>())
      .def_readwrite("coning_compensation", &StrapdownOptions::coning_compensation)
      .def_readwrite("rotation_compensation", &StrapdownOptions::rotation_compensation)
      .def_readwrite("sculling_compensation", &StrapdownOptions::sculling_compensation)
      .def_readwrite("samples", &StrapdownOptions::samples, "increments in the coning/sculling terms: 2 (thesis) … 6")
      .def_readwrite("position_integration", &StrapdownOptions::position_integration)
      .def_readwrite("earth_rate", &StrapdownOptions::earth_rate)
      .def_readwrite("latitude_rad", &StrapdownOptions::latitude_rad)
      .def_readwrite("gravity_n", &StrapdownOptions::gravity_n)
      .def_property(
          "prefilter", [](const StrapdownOptions& o) { return o.prefilter.enabled; },
          [](StrapdownOptions& o, bool on) { o.prefilter.enabled = on; },
          "thesis §2.2.8 band-pass (HP 0.5 Hz, LP 2 Hz) before the mechanization; drops g_n")
      .def_property(
          "prefilter_highpass_hz", [](const StrapdownOptions& o) { return o.prefilter.highpass_hz; },
          [](StrapdownOptions& o, double f) { o.prefilter.highpass_hz = f; })
      .def_property(
          "prefilter_lowpass_hz", [](const StrapdownOptions& o) { return o.prefilter.lowpass_hz; },
          [](StrapdownOptions& o, double f) { o.prefilter.lowpass_hz = f; });

  py::class_<PyStrapdown>(m, "Strapdown",
                          "Strapdown navigator of the IMU point and the tool tip (tip_navigator.hpp), NED, "
                          "q_nb as [w, x, y, z].")
      .def(py::init<const Vec3&, const Vec3&, const Eigen::Vector4d&, const StrapdownOptions&, const Vec3&,
                    const Vec3&, std::int64_t, bool>(),
           py::arg("position"), py::arg("velocity"), py::arg("q"), py::arg("options") = StrapdownOptions{},
           py::arg("lever_arm_b") = default_lever_arm(), py::arg("omega_b") = Vec3::Zero(), py::arg("t_ns") = 0,
           py::arg("at_tip") = false,
           "Start from the IMU point's position/velocity (or the tip's, with at_tip=True), attitude q and body "
           "rate omega_b at t_ns.")
      .def("prime", &PyStrapdown::prime, py::arg("dtheta"), py::arg("dvel"), py::arg("dt"),
           "Supply the increments just before the start (oldest first) for the multi-sample terms.")
      .def("run", &PyStrapdown::run, py::arg("dtheta"), py::arg("dvel"), py::arg("dt"), py::arg("t_ns") = py::none(),
           "Propagate over N increments (dtheta, dvel N×3; dt N or a scalar; t_ns optional, else accumulated). "
           "Returns dict t_ns, position, velocity (IMU point, N×3), q (N×4), tip_position, tip_velocity (N×3). "
           "Continues from the previous call.")
      .def_property_readonly("position", [](const PyStrapdown& s) { return s.navigator().imu_state().position; })
      .def_property_readonly("velocity", [](const PyStrapdown& s) { return s.navigator().imu_state().velocity; })
      .def_property_readonly("q", [](const PyStrapdown& s) { return wxyz(s.navigator().imu_state().q_nb); })
      .def_property_readonly("t_ns", [](const PyStrapdown& s) { return s.navigator().imu_state().t_ns; })
      .def_property_readonly("tip_position", [](const PyStrapdown& s) { return s.navigator().tip().position; })
      .def_property_readonly("tip_velocity", [](const PyStrapdown& s) { return s.navigator().tip().velocity; })
      .def_property_readonly("lever_arm_b", [](const PyStrapdown& s) { return s.navigator().lever_arm_b(); });

  m.def(
      "align_in_holder",
      [](const py::handle& dvel_in, const py::handle& dt_in, const py::object& dtheta_in, const Vec3& tip_position_n,
         double heading_rad, const Vec3& lever_arm_b, double gravity, double max_gravity_mismatch) {
        const DoubleArray dvel = rows_of(dvel_in, 3, "dvel");
        const py::ssize_t n = dvel.shape(0);
        const DoubleArray dt = vector_of(dt_in, n, "dt");
        const DoubleArray dtheta = dtheta_in.is_none() ? DoubleArray() : rows_of(dtheta_in, 3, "dtheta");
        if (!dtheta_in.is_none() && dtheta.shape(0) != n) throw py::value_error("dtheta must have N rows");
        if (n == 0) throw py::value_error("alignment: empty static window");
        Vec3 sum_dv = Vec3::Zero(), sum_dtheta = Vec3::Zero();
        double duration = 0.0;
        for (py::ssize_t i = 0; i < n; ++i) {
          sum_dv += row3(dvel.data(), i);
          if (!dtheta_in.is_none()) sum_dtheta += row3(dtheta.data(), i);
          duration += dt.data()[i];
        }
        if (!(duration > 0.0)) throw py::value_error("alignment: static window has no duration");
        HolderReference holder;
        holder.tip_position_n = tip_position_n;
        holder.heading_rad = heading_rad;
        AlignmentOptions options;
        options.lever_arm_b = lever_arm_b;
        options.gravity = gravity;
        options.max_gravity_mismatch = max_gravity_mismatch;
        AlignmentResult r;
        try {
          r = align_from_means(sum_dv / duration, sum_dtheta / duration, 0, holder, options);
        } catch (const std::invalid_argument& error) {
          throw py::value_error(error.what());
        }
        py::dict out;
        out["position"] = r.state.position;
        out["velocity"] = r.state.velocity;
        out["q"] = wxyz(r.state.q_nb);
        out["roll"] = r.roll_rad;
        out["pitch"] = r.pitch_rad;
        out["yaw"] = r.yaw_rad;
        out["mean_specific_force"] = r.mean_specific_force_b;
        out["mean_angular_rate"] = r.mean_angular_rate_b;
        out["gravity_mismatch"] = r.gravity_mismatch;
        return out;
      },
      py::arg("dvel"), py::arg("dt"), py::arg("dtheta") = py::none(), py::arg("tip_position_n") = Vec3::Zero(),
      py::arg("heading_rad") = 0.0, py::arg("lever_arm_b") = default_lever_arm(),
      py::arg("gravity") = kStandardGravity, py::arg("max_gravity_mismatch") = 0.05,
      "Holder alignment (thesis §1.3) from a static window: roll/pitch from the mean specific force, yaw = "
      "heading_rad, zero velocity, IMU point = tip − C r. Returns dict position, velocity, q [w,x,y,z], roll, "
      "pitch, yaw, mean_specific_force, mean_angular_rate, gravity_mismatch. ValueError if not static.");

  py::class_<BandPassPrefilter>(m, "BandPassPrefilter",
                                "Thesis §2.2.8 band-pass: Butterworth HP then LP (2nd order each), per channel. "
                                "Removes gravity and slow motion as well as bias and tremor.")
      .def(py::init([](double rate, double hp, double lp) {
             try {
               return BandPassPrefilter(rate, hp, lp);
             } catch (const std::invalid_argument& error) {
               throw py::value_error(error.what());
             }
           }),
           py::arg("sample_rate_hz"), py::arg("highpass_hz") = 0.5, py::arg("lowpass_hz") = 2.0)
      .def(
          "apply",
          [](BandPassPrefilter& self, const py::handle& dtheta_in, const py::handle& dvel_in, const py::handle& dt_in) {
            const IncrementArrays increments(dtheta_in, dvel_in, dt_in, py::none());
            const py::ssize_t n = increments.n;
            DoubleArray dtheta = matrix(n, 3), dvel = matrix(n, 3);
            double* th = dtheta.mutable_data();
            double* dv = dvel.mutable_data();
            {
              py::gil_scoped_release release;
              for (py::ssize_t i = 0; i < n; ++i) {
                const ImuIncrement out = self.apply(increments.at(i, 0));
                put3(th, i, out.delta_theta);
                put3(dv, i, out.delta_velocity);
              }
            }
            return py::make_tuple(dtheta, dvel);
          },
          py::arg("dtheta"), py::arg("dvel"), py::arg("dt"),
          "Filter increments (rates Δθ/dt and forces Δv/dt, back to increments); returns (dtheta, dvel). Stateful.")
      .def("reset", &BandPassPrefilter::reset);

  m.def(
      "tip_position",
      [](const py::handle& imu_position, const py::handle& q, const Vec3& lever_arm_b) {
        const DoubleArray p = rows_of(imu_position, 3, "imu_position");
        const DoubleArray qa = rows_of(q, 4, "q");
        if (qa.shape(0) != p.shape(0)) throw py::value_error("q must have as many rows as imu_position");
        DoubleArray out = matrix(p.shape(0), 3);
        for (py::ssize_t i = 0; i < p.shape(0); ++i) {
          put3(out.mutable_data(), i, tip_position(row3(p.data(), i), row_quat(qa.data(), i), lever_arm_b));
        }
        return out;
      },
      py::arg("imu_position"), py::arg("q"), py::arg("lever_arm_b") = default_lever_arm(),
      "p_P = p_A + C r (N×3), thesis eq. 2.29.");
  m.def(
      "tip_acceleration",
      [](const py::handle& q, const py::handle& f, const py::handle& omega, const py::handle& omega_dot,
         const Vec3& lever_arm_b, const Vec3& gravity_n) {
        const DoubleArray qa = rows_of(q, 4, "q");
        const py::ssize_t n = qa.shape(0);
        const DoubleArray fa = rows_of(f, 3, "specific_force"), wa = rows_of(omega, 3, "omega"),
                          wda = rows_of(omega_dot, 3, "omega_dot");
        if (fa.shape(0) != n || wa.shape(0) != n || wda.shape(0) != n) {
          throw py::value_error("q, specific_force, omega, omega_dot must have the same number of rows");
        }
        DoubleArray a = matrix(n, 3), tangential = matrix(n, 3), normal = matrix(n, 3);
        for (py::ssize_t i = 0; i < n; ++i) {
          const TipAccelerationTerms t = tip_acceleration_terms(row_quat(qa.data(), i), row3(fa.data(), i),
                                                                row3(wa.data(), i), row3(wda.data(), i), lever_arm_b,
                                                                gravity_n);
          put3(a.mutable_data(), i, t.tip_acceleration_n);
          put3(tangential.mutable_data(), i, t.tangential_b);
          put3(normal.mutable_data(), i, t.normal_b);
        }
        py::dict out;
        out["acceleration"] = a;
        out["tangential_b"] = tangential;
        out["normal_b"] = normal;
        return out;
      },
      py::arg("q"), py::arg("specific_force"), py::arg("omega"), py::arg("omega_dot"),
      py::arg("lever_arm_b") = default_lever_arm(), py::arg("gravity_n") = Vec3(0.0, 0.0, kStandardGravity),
      "Thesis eq. 2.23–2.30 (full rotation): a_P = C (f − a_t − a_n) + g_n with a_t = ω̇ × r_A/P, a_n = ω × "
      "(ω × r_A/P), r_A/P = −r. Returns dict acceleration (NED), tangential_b, normal_b (N×3).");
}
