#pragma once
// Scalar-templated OpenCV pinhole + (k1, k2, p1, p2, k3) projection, for Ceres automatic differentiation.
//
// Why a copy of the camera model here: Ceres' AutoDiffCostFunction evaluates the residual with
// ceres::Jet<double, N> in place of double, so the projection must be a template over the scalar type. The
// formula is OpenCV's (cv::projectPoints, and thesis eq. 3.3–3.5 with zero skew) term for term; the test
// test_calib_projection.cpp checks it against cv::projectPoints to 1e-9 px.
//
//   x' = X/Z, y' = Y/Z, r² = x'² + y'²                                      (thesis eq. 3.2, d² = r²)
//   radial = 1 + k1 r² + k2 r⁴ + k3 r⁶                                     (thesis eq. 3.3, d_r)
//   x'' = x' radial + 2 p1 x'y' + p2 (r² + 2x'²)                            (thesis eq. 3.3, d_t)
//   y'' = y' radial + p1 (r² + 2y'²) + 2 p2 x'y'
//   u = fx x'' + cx,  v = fy y'' + cy                                       (thesis eq. 3.5)
//
// Intrinsic parameter block layout (9): fx, fy, cx, cy, k1, k2, p1, p2, k3.
namespace tiptrack::vision {

inline constexpr int kIntrinsicBlockSize = 9;

template <typename T>
void project_opencv(const T* intrinsics, const T* point_cam, T* pixel) {
  const T& fx = intrinsics[0];
  const T& fy = intrinsics[1];
  const T& cx = intrinsics[2];
  const T& cy = intrinsics[3];
  const T& k1 = intrinsics[4];
  const T& k2 = intrinsics[5];
  const T& p1 = intrinsics[6];
  const T& p2 = intrinsics[7];
  const T& k3 = intrinsics[8];
  const T xn = point_cam[0] / point_cam[2];
  const T yn = point_cam[1] / point_cam[2];
  const T r2 = xn * xn + yn * yn;
  const T radial = T(1.0) + r2 * (k1 + r2 * (k2 + r2 * k3));
  const T two_xy = T(2.0) * xn * yn;
  const T xd = xn * radial + p1 * two_xy + p2 * (r2 + T(2.0) * xn * xn);
  const T yd = yn * radial + p1 * (r2 + T(2.0) * yn * yn) + p2 * two_xy;
  pixel[0] = fx * xd + cx;
  pixel[1] = fy * yd + cy;
}

}  // namespace tiptrack::vision
