#pragma once
// Which groups of error terms an ImuErrorModel applies.

namespace tiptrack::imu {

struct ErrorSwitches {
  bool white_noise = true;    ///< ARW / VRW
  bool bias_drift = true;     ///< Gauss–Markov bias instability + rate random walk
  bool deterministic = true;  ///< scale factor (linear, nonlinear, asymmetric), misalignment, mounting,
                              ///< turn-on bias, g-sensitivity
  bool thermal = true;        ///< temperature polynomials of bias and scale factor, dT/dt hysteresis
  bool quantization = true;
  bool saturation = true;
  bool bandwidth = true;

  static ErrorSwitches all_on() { return ErrorSwitches{}; }
  static ErrorSwitches all_off() { return ErrorSwitches{false, false, false, false, false, false, false}; }
};

}  // namespace tiptrack::imu
