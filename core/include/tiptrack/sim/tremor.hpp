#pragma once
// Physiological tremor, 2.5–17 Hz by default: per axis a seeded sum of a few sinusoids of small amplitude
// (~0.2 mm of tip position, ~0.1° of attitude), added on top of the voluntary motion of planar-path and
// hand-3d. Applied as p += δp(t) and q = q_voluntary ⊗ Rz(δψ) ⊗ Ry(δθ) ⊗ Rx(δφ).
#include "tiptrack/sim/jet_pose.hpp"
#include "tiptrack/sim/sinusoid_sum.hpp"
#include "tiptrack/sim/trajectory.hpp"

namespace tiptrack::sim {

class Tremor {
 public:
  Tremor() = default;
  Tremor(std::mt19937_64& rng, const TrajectoryOptions& o)
      : position_(SinusoidSum3::random(rng, o.tremor_components, o.tremor_min_frequency_hz,
                                       o.tremor_max_frequency_hz, o.tremor_position_amplitude_m,
                                       SinusoidSum::Weighting::kRandom)),
        attitude_(SinusoidSum3::random(rng, o.tremor_components, o.tremor_min_frequency_hz,
                                       o.tremor_max_frequency_hz, o.tremor_attitude_amplitude_rad,
                                       SinusoidSum::Weighting::kRandom)) {}

  template <class S>
  JetVec3<S> position_offset(const S& t) const {
    return {position_.axis[0](t), position_.axis[1](t), position_.axis[2](t)};
  }

  template <class S>
  JetQuat<S> attitude_offset(const S& t) const {
    return euler_zyx(attitude_.axis[0](t), attitude_.axis[1](t), attitude_.axis[2](t));
  }

 private:
  SinusoidSum3 position_;
  SinusoidSum3 attitude_;
};

}  // namespace tiptrack::sim
