#pragma once
// Core value types shared by every module. SI units throughout (m, s, rad, m/s, m/s^2); temperatures are
// in degrees Celsius, the unit every data sheet and chamber speaks. Time stamps are int64 nanoseconds on the
// run's one monotonic clock; intervals used in arithmetic are double seconds.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>

namespace tiptrack {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Quat = Eigen::Quaterniond;  // Hamilton, stored (x,y,z,w) by Eigen; exposed to Python as [w,x,y,z]

/// Standard gravity, the default magnitude of g along +z (down) of the NED navigation frame.
inline constexpr double kStandardGravity = 9.80665;
/// Earth rotation rate (WGS-84), rad/s.
inline constexpr double kEarthRate = 7.2921150e-5;

/// One IMU output interval (t_ns - dt, t_ns]: the integrated angular rate and specific force over it, as a
/// strapdown IMU reports them (Δθ in rad, Δv in m/s, both in the triad/body axes), and the sensor temperature.
struct ImuIncrement {
  std::int64_t t_ns = 0;       ///< end of the interval
  double dt = 0.0;             ///< interval length, s
  Vec3 delta_theta = Vec3::Zero();
  Vec3 delta_velocity = Vec3::Zero();
  double temperature_c = 25.0;
};

/// Exact rigid-body kinematics of the tool at one instant. Positions and velocities in the navigation frame
/// (NED), angular rate and angular acceleration of body w.r.t. navigation expressed in body axes.
struct KinematicState {
  Vec3 position = Vec3::Zero();
  Vec3 velocity = Vec3::Zero();
  Vec3 acceleration = Vec3::Zero();
  Quat q_nb = Quat::Identity();     ///< body -> navigation (C_b^n)
  Vec3 omega_b = Vec3::Zero();      ///< ω_nb^b, rad/s
  Vec3 omega_dot_b = Vec3::Zero();  ///< dω_nb^b/dt, rad/s^2
};

inline std::int64_t seconds_to_ns(double seconds) { return static_cast<std::int64_t>(seconds * 1e9 + (seconds >= 0 ? 0.5 : -0.5)); }
inline double ns_to_seconds(std::int64_t ns) { return static_cast<double>(ns) * 1e-9; }

}  // namespace tiptrack
