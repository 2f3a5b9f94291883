#pragma once
// The vision measurement of the thesis' filters: the triangulated tip r̃ and the velocity differentiated
// from it (thesis eq. 4.4, 4.24): ṽ_l = (r̃_l − r̃_{l−1}) / (t_l − t_{l−1}).
//
// Noise. The thesis gives one S for z = [r̃, ṽ]. Here each part carries its own covariance, derived from the
// positions' covariances S_l (independent frames):
//   cov(r̃_l) = S_l,   cov(ṽ_l) = (S_l + S_{l−1}) / Δt² + σ_m² I,   cov(r̃_l, ṽ_l) = S_l / Δt,
// σ_m being the chord's model error (VisionVelocityOptions::model_sigma_m_s). The thesis' smoothing and
// low-pass of the differentiated signal (§4.1.2) is not applied: its lag and shape are not given, and the
// chord over one frame interval is already the least-noise two-point estimate.
#include "tiptrack/fusion/thesis_ekf_options.hpp"
#include "tiptrack/fusion/tip_filter.hpp"

#include <Eigen/Core>

namespace tiptrack::fusion {

struct ThesisVisionMeasurement {
  std::int64_t position_t_ns = 0;
  Vec3 position_n = Vec3::Zero();
  bool has_velocity = false;
  std::int64_t velocity_t_ns = 0;  ///< epoch the velocity is taken to hold at (VisionVelocityEpoch)
  Vec3 velocity_n = Vec3::Zero();
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity();  ///< [r; v], as above
};

class ThesisVisionDifferentiator {
 public:
  explicit ThesisVisionDifferentiator(const VisionVelocityOptions& options) : options_(options) {}
  void reset() { has_previous_ = had_previous_ = false; }
  /// The measurement of a new frame (with a velocity when the previous frame is recent enough).
  ThesisVisionMeasurement add(const TipPositionMeasurement& frame);
  /// Forget the last added frame (rejected by a gate): the next chord starts from the frame before.
  void drop_last() {
    has_previous_ = had_previous_;
    previous_ = before_previous_;
  }

 private:
  VisionVelocityOptions options_;
  bool has_previous_ = false, had_previous_ = false;
  TipPositionMeasurement previous_, before_previous_;
};

inline ThesisVisionMeasurement ThesisVisionDifferentiator::add(const TipPositionMeasurement& frame) {
  ThesisVisionMeasurement m;
  m.position_t_ns = frame.t_ns;
  m.position_n = frame.position_n;
  m.covariance.setZero();
  m.covariance.topLeftCorner<3, 3>() = frame.covariance;
  if (options_.enabled && has_previous_) {
    const double baseline = ns_to_seconds(frame.t_ns - previous_.t_ns);
    if (baseline > 0.0 && baseline <= options_.max_baseline_s) {
      m.has_velocity = true;
      m.velocity_n = (frame.position_n - previous_.position_n) / baseline;
      m.velocity_t_ns = options_.epoch == VisionVelocityEpoch::kMidpoint ? previous_.t_ns + (frame.t_ns - previous_.t_ns) / 2
                                                                          : frame.t_ns;
      m.covariance.bottomRightCorner<3, 3>() =
          (frame.covariance + previous_.covariance) / (baseline * baseline) +
          options_.model_sigma_m_s * options_.model_sigma_m_s * Mat3::Identity();
      m.covariance.topRightCorner<3, 3>() = frame.covariance / baseline;
      m.covariance.bottomLeftCorner<3, 3>() = frame.covariance.transpose() / baseline;
    }
  }
  before_previous_ = previous_;
  had_previous_ = has_previous_;
  previous_ = frame;
  has_previous_ = true;
  return m;
}

}  // namespace tiptrack::fusion
