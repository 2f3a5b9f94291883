#include "tiptrack/vision/camera_model.hpp"

#include "tiptrack/common/rotation.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

namespace tiptrack {

IntrinsicVector CameraIntrinsics::as_vector() const {
  IntrinsicVector v;
  v << fx, fy, skew, cx, cy, k1, k2, k3, p1, p2;
  return v;
}

CameraIntrinsics CameraIntrinsics::from_vector(const IntrinsicVector& v, int width_px, int height_px) {
  CameraIntrinsics c;
  c.fx = v[0];
  c.fy = v[1];
  c.skew = v[2];
  c.cx = v[3];
  c.cy = v[4];
  c.k1 = v[5];
  c.k2 = v[6];
  c.k3 = v[7];
  c.p1 = v[8];
  c.p2 = v[9];
  c.width = width_px;
  c.height = height_px;
  return c;
}

Mat3 CameraIntrinsics::camera_matrix() const {
  Mat3 k;
  k << fx, skew, cx, 0.0, fy, cy, 0.0, 0.0, 1.0;
  return k;
}

Eigen::Matrix<double, 5, 1> CameraIntrinsics::opencv_distortion() const {
  Eigen::Matrix<double, 5, 1> d;
  d << k1, k2, p1, p2, k3;
  return d;
}

CameraIntrinsics CameraIntrinsics::from_opencv(const Mat3& k, const double* distortion, int distortion_count,
                                               int width_px, int height_px) {
  if (distortion_count != 0 && distortion_count != 4 && distortion_count != 5 && distortion_count != 8 &&
      distortion_count != 12 && distortion_count != 14) {
    throw std::invalid_argument("distortion vector must have 0, 4, 5, 8, 12 or 14 coefficients");
  }
  // Only the 5-coefficient model is represented: any rational / thin-prism / tilt term must be zero.
  for (int i = 5; i < distortion_count; ++i) {
    if (distortion[i] != 0.0) {
      throw std::invalid_argument("only OpenCV's 5-coefficient distortion model (k1 k2 p1 p2 k3) is supported");
    }
  }
  if (k(1, 0) != 0.0 || k(2, 0) != 0.0 || k(2, 1) != 0.0 || k(2, 2) != 1.0) {
    throw std::invalid_argument("camera matrix K must be upper triangular with K[2,2] = 1");
  }
  CameraIntrinsics c;
  c.fx = k(0, 0);
  c.skew = k(0, 1);
  c.cx = k(0, 2);
  c.fy = k(1, 1);
  c.cy = k(1, 2);
  const auto coefficient = [&](int i) { return i < distortion_count ? distortion[i] : 0.0; };
  c.k1 = coefficient(0);
  c.k2 = coefficient(1);
  c.p1 = coefficient(2);
  c.p2 = coefficient(3);
  c.k3 = coefficient(4);
  c.width = width_px;
  c.height = height_px;
  return c;
}

namespace {

/// Smallest s = r² > 0 where d/dr [r·(1 + k1 r² + k2 r⁴ + k3 r⁶)] = 1 + 3k1 s + 5k2 s² + 7k3 s³ vanishes.
double first_fold_radius_sq(const CameraIntrinsics& c) {
  const auto slope = [&](double s) { return 1.0 + s * (3.0 * c.k1 + s * (5.0 * c.k2 + s * 7.0 * c.k3)); };
  constexpr double kSearchLimit = 64.0;  // r = 8, i.e. ±83° off axis: beyond any real lens' field
  constexpr double kStep = 1e-3;
  double previous = 0.0;
  for (double s = kStep; s <= kSearchLimit; s += kStep) {
    if (slope(s) <= 0.0) {
      double lo = previous, hi = s;
      for (int i = 0; i < 60; ++i) {
        const double mid = 0.5 * (lo + hi);
        (slope(mid) > 0.0 ? lo : hi) = mid;
      }
      return lo;
    }
    previous = s;
  }
  return std::numeric_limits<double>::infinity();
}

}  // namespace

CameraModel::CameraModel(const CameraIntrinsics& intrinsics) : intrinsics_(intrinsics) {
  if (!(intrinsics.fx > 0.0) || !(intrinsics.fy > 0.0)) {
    throw std::invalid_argument("focal lengths fx, fy must be positive");
  }
  if (intrinsics.width <= 0 || intrinsics.height <= 0) {
    throw std::invalid_argument("image width and height must be positive");
  }
  monotonic_radius_sq_ = first_fold_radius_sq(intrinsics);
}

Vec2 CameraModel::distort(const Vec2& n, Eigen::Matrix2d* d_normalized) const {
  const CameraIntrinsics& c = intrinsics_;
  const double x = n.x(), y = n.y();
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (c.k1 + r2 * (c.k2 + r2 * c.k3));
  const Vec2 d(x * radial + 2.0 * c.p1 * x * y + c.p2 * (r2 + 2.0 * x * x),
               y * radial + c.p1 * (r2 + 2.0 * y * y) + 2.0 * c.p2 * x * y);
  if (d_normalized) {
    // ∂radial/∂x = 2x·R', R' = ∂radial/∂r² = k1 + 2k2 r² + 3k3 r⁴.
    const double dradial = c.k1 + r2 * (2.0 * c.k2 + r2 * 3.0 * c.k3);
    (*d_normalized)(0, 0) = radial + 2.0 * x * x * dradial + 2.0 * c.p1 * y + 6.0 * c.p2 * x;
    (*d_normalized)(0, 1) = 2.0 * x * y * dradial + 2.0 * c.p1 * x + 2.0 * c.p2 * y;
    (*d_normalized)(1, 0) = 2.0 * x * y * dradial + 2.0 * c.p1 * x + 2.0 * c.p2 * y;
    (*d_normalized)(1, 1) = radial + 2.0 * y * y * dradial + 6.0 * c.p1 * y + 2.0 * c.p2 * x;
  }
  return d;
}

Vec2 CameraModel::project(const Vec3& p, Mat23* d_point, Mat2Intrinsics* d_intrinsics) const {
  const CameraIntrinsics& c = intrinsics_;
  const double inv_z = 1.0 / p.z();
  const Vec2 n(p.x() * inv_z, p.y() * inv_z);
  Eigen::Matrix2d d_distort;
  const Vec2 d = distort(n, d_point ? &d_distort : nullptr);
  const Vec2 pixel(c.fx * d.x() + c.skew * d.y() + c.cx, c.fy * d.y() + c.cy);
  if (d_point) {
    Eigen::Matrix2d d_pixel_d_distorted;
    d_pixel_d_distorted << c.fx, c.skew, 0.0, c.fy;
    Mat23 d_normalized_d_point;
    d_normalized_d_point << inv_z, 0.0, -n.x() * inv_z, 0.0, inv_z, -n.y() * inv_z;
    *d_point = d_pixel_d_distorted * d_distort * d_normalized_d_point;
  }
  if (d_intrinsics) {
    const double x = n.x(), y = n.y();
    const double r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
    // ∂(x'', y'')/∂(k1, k2, k3) = (x', y')·(r², r⁴, r⁶); ∂/∂p1 = (2x'y', r²+2y'²); ∂/∂p2 = (r²+2x'², 2x'y').
    Eigen::Matrix<double, 2, 5> d_distorted_d_coeffs;
    d_distorted_d_coeffs << x * r2, x * r4, x * r6, 2.0 * x * y, r2 + 2.0 * x * x,  //
        y * r2, y * r4, y * r6, r2 + 2.0 * y * y, 2.0 * x * y;
    Eigen::Matrix2d d_pixel_d_distorted;
    d_pixel_d_distorted << c.fx, c.skew, 0.0, c.fy;
    d_intrinsics->setZero();
    (*d_intrinsics)(0, 0) = d.x();  // fx
    (*d_intrinsics)(1, 1) = d.y();  // fy
    (*d_intrinsics)(0, 2) = d.y();  // skew
    (*d_intrinsics)(0, 3) = 1.0;    // cx
    (*d_intrinsics)(1, 4) = 1.0;    // cy
    d_intrinsics->block<2, 5>(0, 5) = d_pixel_d_distorted * d_distorted_d_coeffs;
  }
  return pixel;
}

Vec2 CameraModel::project(const Vec3& point_world, const Eigen::Isometry3d& T_world_cam, Mat23* d_point_world,
                          Mat26* d_pose, Mat2Intrinsics* d_intrinsics) const {
  const Mat3 R_world_cam = T_world_cam.linear();
  const Vec3 point_cam = R_world_cam.transpose() * (point_world - T_world_cam.translation());
  Mat23 d_point_cam;
  const bool need_point = d_point_world != nullptr || d_pose != nullptr;
  const Vec2 pixel = project(point_cam, need_point ? &d_point_cam : nullptr, d_intrinsics);
  if (d_point_world) *d_point_world = d_point_cam * R_world_cam.transpose();
  if (d_pose) {
    d_pose->leftCols<3>() = d_point_cam * skew(point_cam);  // ∂P_c/∂δφ = [P_c]×
    d_pose->rightCols<3>() = -d_point_cam;                   // ∂P_c/∂δρ = −I
  }
  return pixel;
}

Vec2 CameraModel::undistort(const Vec2& pixel) const {
  const CameraIntrinsics& c = intrinsics_;
  const double yd = (pixel.y() - c.cy) / c.fy;
  const Vec2 distorted((pixel.x() - c.cx - c.skew * yd) / c.fx, yd);
  // Newton on f(n) = distort(n) − distorted. Starting from n = distorted converges for any pixel inside the
  // monotonic region of the lens; the step is halved whenever it would not reduce the residual.
  Vec2 n = distorted;
  Eigen::Matrix2d jacobian;
  Vec2 residual = distort(n, &jacobian) - distorted;
  for (int iteration = 0; iteration < 100; ++iteration) {
    const double residual_norm = residual.norm();
    if (residual_norm < 1e-15) return n;
    const Vec2 step = jacobian.partialPivLu().solve(residual);
    double scale = 1.0;
    Vec2 candidate = n - step;
    Eigen::Matrix2d candidate_jacobian;
    Vec2 candidate_residual = distort(candidate, &candidate_jacobian) - distorted;
    while (candidate_residual.norm() > residual_norm && scale > 1e-6) {
      scale *= 0.5;
      candidate = n - scale * step;
      candidate_residual = distort(candidate, &candidate_jacobian) - distorted;
    }
    n = candidate;
    residual = candidate_residual;
    jacobian = candidate_jacobian;
    if ((scale * step).norm() < 1e-14 * (1.0 + n.norm())) {
      break;
    }
  }
  if (!(residual.norm() < 1e-12) || n.squaredNorm() > monotonic_radius_sq_) {
    return Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
  }
  return n;
}

Vec3 CameraModel::unproject(const Vec2& pixel) const {
  const Vec2 n = undistort(pixel);
  return Vec3(n.x(), n.y(), 1.0).normalized();
}

bool CameraModel::in_image(const Vec2& pixel, double margin_px) const {
  // Pixel centres run from 0 to width−1; the sensitive area from −0.5 to width−0.5.
  return pixel.x() >= -0.5 + margin_px && pixel.y() >= -0.5 + margin_px &&
         pixel.x() <= intrinsics_.width - 0.5 - margin_px && pixel.y() <= intrinsics_.height - 0.5 - margin_px;
}

}  // namespace tiptrack
