#pragma once
// Pinhole camera with radial and tangential distortion: thesis eq. 3.2-3.5, in OpenCV's parameterisation.
//
// Projection of a point P_c = [X, Y, Z] given in the camera frame (z along the optical axis, x right, y down):
//   x' = X/Z,  y' = Y/Z,  r² = x'² + y'²                                     (thesis eq. 3.2, d² = r²)
//   radial = 1 + k1 r² + k2 r⁴ + k3 r⁶                                        (thesis eq. 3.3, α_x=k1, α_y=k2)
//   x'' = x' radial + 2 p1 x'y' + p2 (r² + 2x'²)                              (thesis eq. 3.3 d_t, β_x=p1,
//   y'' = y' radial + p1 (r² + 2y'²) + 2 p2 x'y'                               β_y=p2)
//   u = fx x'' + skew y'' + cx,   v = fy y'' + cy                             (thesis eq. 3.4-3.5)
// This is exactly cv::projectPoints with K = [[fx, skew, cx], [0, fy, cy], [0, 0, 1]] and
// D = [k1, k2, p1, p2, k3] when skew = 0. OpenCV's projectPoints has no skew term; the extension here puts the
// skew in K (K(0,1), in pixels) acting on the *distorted* normalised coordinates, which is the convention of
// the MATLAB Camera Calibration Toolbox that the thesis used (alpha_c = skew / fx) and of cv::undistortPoints
// with a full K. The thesis' fx, fy are k·f·s_u and l·f (eq. 3.2): focal length times pixel density, with
// the image scale factor s_u on the x axis.
//
// Unprojection inverts the distortion by Newton's method on the 2x2 system distort(x', y') = (x'', y''),
// iterated until the step is below 1e-14 (the result reprojects to better than 1e-12 of a normalised unit).
//
// Intrinsic parameter order everywhere (Jacobians, Python arrays):
//   [fx, fy, skew, cx, cy, k1, k2, k3, p1, p2]
// Pose perturbation for the pose Jacobian: T_world_cam ← T_world_cam · Exp([δφ; δρ]) (right, i.e. in camera
// axes), δφ the rotation vector and δρ the translation, both expressed in the camera frame. To first order
// P_c ← (I − [δφ]×) P_c − δρ, so ∂P_c/∂δφ = [P_c]×, ∂P_c/∂δρ = −I.
#include "tiptrack/common/types.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace tiptrack {

using Vec2 = Eigen::Vector2d;

inline constexpr int kIntrinsicCount = 10;
using IntrinsicVector = Eigen::Matrix<double, kIntrinsicCount, 1>;
using Mat23 = Eigen::Matrix<double, 2, 3>;
using Mat26 = Eigen::Matrix<double, 2, 6>;
using Mat2Intrinsics = Eigen::Matrix<double, 2, kIntrinsicCount>;

struct CameraIntrinsics {
  double fx = 500.0, fy = 500.0;  ///< focal lengths in pixels (thesis k·f·s_u and l·f)
  double skew = 0.0;              ///< K(0,1) in pixels (MATLAB alpha_c·fx); 0 = OpenCV
  double cx = 320.0, cy = 240.0;  ///< principal point, pixels (origin at the centre of the top-left pixel)
  double k1 = 0.0, k2 = 0.0, k3 = 0.0;  ///< radial distortion
  double p1 = 0.0, p2 = 0.0;            ///< tangential distortion
  int width = 640, height = 480;        ///< image size, pixels

  IntrinsicVector as_vector() const;
  static CameraIntrinsics from_vector(const IntrinsicVector& v, int width, int height);
  /// K (3x3) and D = [k1, k2, p1, p2, k3], OpenCV's layout.
  Mat3 camera_matrix() const;
  Eigen::Matrix<double, 5, 1> opencv_distortion() const;
  /// From OpenCV's K and D (D of length 4, 5 or 8 with the rational terms zero; see CameraModel::from_opencv).
  static CameraIntrinsics from_opencv(const Mat3& K, const double* distortion, int distortion_count, int width,
                                      int height);
};

class CameraModel {
 public:
  CameraModel() = default;
  explicit CameraModel(const CameraIntrinsics& intrinsics);

  const CameraIntrinsics& intrinsics() const { return intrinsics_; }

  /// Distortion of normalised coordinates (x', y') → (x'', y''), optionally with its 2x2 Jacobian.
  Vec2 distort(const Vec2& normalized, Eigen::Matrix2d* d_normalized = nullptr) const;

  /// Pixel of a point in the camera frame. Jacobians (optional): w.r.t. the point (2x3) and the intrinsics
  /// (2x10). The point must have Z ≠ 0; use in_front() first for points that may lie behind.
  Vec2 project(const Vec3& point_cam, Mat23* d_point = nullptr, Mat2Intrinsics* d_intrinsics = nullptr) const;

  /// Pixel of a world point seen by a camera whose pose is T_world_cam (maps camera coordinates to world).
  /// Jacobians (optional): w.r.t. the world point (2x3) and the pose perturbation [δφ; δρ] (2x6, see top).
  Vec2 project(const Vec3& point_world, const Eigen::Isometry3d& T_world_cam, Mat23* d_point_world = nullptr,
               Mat26* d_pose = nullptr, Mat2Intrinsics* d_intrinsics = nullptr) const;

  /// Undistorted normalised coordinates (x', y') of a pixel (the point on the z = 1 plane). NaN if the
  /// iteration does not converge (pixel far outside the domain where the distortion is invertible).
  Vec2 undistort(const Vec2& pixel) const;
  /// Unit ray in the camera frame through a pixel: [x', y', 1] / |[x', y', 1]|.
  Vec3 unproject(const Vec2& pixel) const;

  bool in_image(const Vec2& pixel, double margin_px = 0.0) const;

  /// Largest r² = x'²+y'² up to which the radial distortion r·radial(r) is monotonic (∞ if always). Points
  /// beyond it fold back into the image and must be treated as not seen.
  double monotonic_radius_sq() const { return monotonic_radius_sq_; }

 private:
  CameraIntrinsics intrinsics_;
  double monotonic_radius_sq_ = 0.0;
};

}  // namespace tiptrack
