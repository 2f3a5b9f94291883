#include "tiptrack/vision/triangulation.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <stdexcept>

namespace tiptrack {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// One usable observation, prepared once: pixel, weight, back-projected ray in the world frame.
struct View {
  int camera = -1;
  Vec2 pixel;
  Vec2 normalized;  // undistorted (x', y')
  double sigma = 1.0;
  Vec3 centre;     // world
  Vec3 direction;  // unit, world
};

struct Views {
  std::array<View, kMaxTriangulationViews> view;
  int count = 0;
};

Views prepare(const CameraRig& rig, const PixelObservation* observations, int count, TriangulationResult* result) {
  if (rig.size() > static_cast<std::size_t>(kMaxTriangulationViews)) {
    throw std::invalid_argument("triangulation supports at most 16 cameras");
  }
  result->reprojection_px.fill(kNaN);
  result->ray_residual_m.fill(kNaN);
  result->inlier.fill(false);
  result->observed_by.fill(false);
  Views views;
  for (int k = 0; k < count; ++k) {
    const PixelObservation& o = observations[k];
    if (o.camera < 0 || o.camera >= static_cast<int>(rig.size())) {
      throw std::invalid_argument("observation camera index out of range");
    }
    if (result->observed_by[o.camera]) throw std::invalid_argument("two observations for one camera");
    if (!o.pixel.allFinite() || !(o.sigma_px > 0.0)) continue;  // not seen
    const RigCamera& camera = rig.camera(static_cast<std::size_t>(o.camera));
    const Vec2 n = camera.model.undistort(o.pixel);
    if (!n.allFinite()) continue;
    View& v = views.view[views.count++];
    v.camera = o.camera;
    v.pixel = o.pixel;
    v.normalized = n;
    v.sigma = o.sigma_px;
    v.centre = camera.centre();
    v.direction = (camera.T_world_cam.linear() * Vec3(n.x(), n.y(), 1.0)).normalized();
    result->observed_by[o.camera] = true;
  }
  result->observed = views.count;
  return views;
}

double depth_in(const RigCamera& camera, const Vec3& point_world) {
  return camera.T_world_cam.linear().col(2).dot(point_world - camera.T_world_cam.translation());
}

/// Linear DLT over the views selected by `mask` (bit k = views.view[k]). False if degenerate.
bool dlt(const CameraRig& rig, const Views& views, unsigned mask, Vec3* point) {
  Vec3 mean = Vec3::Zero();
  int n = 0;
  for (int k = 0; k < views.count; ++k) {
    if (mask & (1u << k)) {
      mean += views.view[k].centre;
      ++n;
    }
  }
  if (n < 2) return false;
  mean /= n;
  double scale = 0.0;
  for (int k = 0; k < views.count; ++k) {
    if (mask & (1u << k)) scale += (views.view[k].centre - mean).norm();
  }
  scale = scale > 0.0 ? scale / n : 1.0;
  // X_w = mean + scale·X̃: P_c = R_cw·X_w + t_cw = [scale·R_cw | R_cw·mean + t_cw]·[X̃; 1].
  Eigen::Matrix4d normal = Eigen::Matrix4d::Zero();
  for (int k = 0; k < views.count; ++k) {
    if (!(mask & (1u << k))) continue;
    const View& v = views.view[k];
    const RigCamera& camera = rig.camera(static_cast<std::size_t>(v.camera));
    const Mat3 r_cw = camera.T_world_cam.linear().transpose();
    Eigen::Matrix<double, 3, 4> projection;
    projection.leftCols<3>() = scale * r_cw;
    projection.col(3) = r_cw * (mean - camera.T_world_cam.translation());
    Eigen::Matrix<double, 2, 4> rows;
    rows.row(0) = v.normalized.x() * projection.row(2) - projection.row(0);
    rows.row(1) = v.normalized.y() * projection.row(2) - projection.row(1);
    normal += rows.transpose() * rows / (v.sigma * v.sigma);
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> solver(normal);
  const Eigen::Vector4d h = solver.eigenvectors().col(0);
  if (!(std::abs(h[3]) > 1e-12 * h.head<3>().norm())) return false;  // point at infinity
  *point = mean + scale * h.head<3>() / h[3];
  return point->allFinite();
}

/// Gauss–Newton refinement on the views in `mask`; writes the covariance. False if it fails.
bool refine(const CameraRig& rig, const Views& views, unsigned mask, const TriangulationOptions& options,
            Vec3* point, Mat3* covariance, int* iterations) {
  Vec3 x = *point;
  Mat3 information = Mat3::Zero();
  for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
    information.setZero();
    Vec3 gradient = Vec3::Zero();
    for (int k = 0; k < views.count; ++k) {
      if (!(mask & (1u << k))) continue;
      const View& v = views.view[k];
      const RigCamera& camera = rig.camera(static_cast<std::size_t>(v.camera));
      if (depth_in(camera, x) < options.min_depth) return false;
      Mat23 jacobian;
      const Vec2 residual = camera.model.project(x, camera.T_world_cam, &jacobian) - v.pixel;
      const double weight = 1.0 / (v.sigma * v.sigma);
      information += weight * jacobian.transpose() * jacobian;
      gradient += weight * jacobian.transpose() * residual;
    }
    const Vec3 step = information.ldlt().solve(gradient);
    if (!step.allFinite()) return false;
    x -= step;
    *iterations = iteration + 1;
    if (step.norm() < 1e-13 * (1.0 + x.norm())) break;
  }
  // Covariance at the solution (re-linearised at the final x).
  information.setZero();
  for (int k = 0; k < views.count; ++k) {
    if (!(mask & (1u << k))) continue;
    const View& v = views.view[k];
    const RigCamera& camera = rig.camera(static_cast<std::size_t>(v.camera));
    if (depth_in(camera, x) < options.min_depth) return false;
    Mat23 jacobian;
    camera.model.project(x, camera.T_world_cam, &jacobian);
    information += jacobian.transpose() * jacobian / (v.sigma * v.sigma);
  }
  const Eigen::FullPivLU<Mat3> lu(information);
  if (!lu.isInvertible()) return false;
  *point = x;
  *covariance = lu.inverse();
  return true;
}

/// Reprojection error of view k at `point`; +∞ if the point is behind the camera.
double reprojection_error(const CameraRig& rig, const View& v, const Vec3& point, double min_depth) {
  const RigCamera& camera = rig.camera(static_cast<std::size_t>(v.camera));
  if (depth_in(camera, point) < min_depth) return std::numeric_limits<double>::infinity();
  return (camera.model.project(point, camera.T_world_cam) - v.pixel).norm();
}

/// Fill per-camera residuals for every observed view, mark `mask` as inliers, and the RMS over them.
void fill_residuals(const CameraRig& rig, const Views& views, unsigned mask, const Vec3& point,
                    const TriangulationOptions& options, TriangulationResult* result) {
  double sum_sq = 0.0;
  int used = 0;
  for (int k = 0; k < views.count; ++k) {
    const View& v = views.view[k];
    const double e = reprojection_error(rig, v, point, options.min_depth);
    result->reprojection_px[v.camera] = e;
    result->ray_residual_m[v.camera] = (point - v.centre - v.direction.dot(point - v.centre) * v.direction).norm();
    const bool in = (mask & (1u << k)) != 0;
    result->inlier[v.camera] = in;
    if (in) {
      sum_sq += e * e;
      ++used;
    }
  }
  result->used = used;
  result->rms_reprojection_px = used > 0 ? std::sqrt(sum_sq / used) : kNaN;
}

unsigned all_views(const Views& views) { return views.count >= 32 ? ~0u : ((1u << views.count) - 1u); }

TriangulationResult nview_on(const CameraRig& rig, const Views& views, unsigned mask,
                             const TriangulationOptions& options, TriangulationResult result) {
  Vec3 point;
  Mat3 covariance;
  int iterations = 0;
  if (!dlt(rig, views, mask, &point) || !refine(rig, views, mask, options, &point, &covariance, &iterations)) {
    result.ok = false;
    return result;
  }
  result.ok = true;
  result.point_world = point;
  result.covariance = covariance;
  result.iterations = iterations;
  fill_residuals(rig, views, mask, point, options, &result);
  return result;
}

/// Midpoint of the common perpendicular of two rays (MATLAB toolbox stereo_triangulation). False if parallel.
bool ray_midpoint(const View& a, const View& b, Vec3* point) {
  // Minimise |a.c + s·a.d − b.c − t·b.d|²: [1, −d_a·d_b; d_a·d_b, −1][s; t] = [(c_b − c_a)·d_a; (c_b − c_a)·d_b].
  const double cos_angle = a.direction.dot(b.direction);
  const double determinant = cos_angle * cos_angle - 1.0;
  if (std::abs(determinant) < 1e-12) return false;
  const Vec3 w = b.centre - a.centre;
  const double wa = w.dot(a.direction), wb = w.dot(b.direction);
  const double s = (-wa + cos_angle * wb) / determinant;
  const double t = (-cos_angle * wa + wb) / determinant;
  *point = 0.5 * (a.centre + s * a.direction + b.centre + t * b.direction);
  return true;
}

}  // namespace

TriangulationResult triangulate_nview(const CameraRig& rig, const PixelObservation* observations, int count,
                                      const TriangulationOptions& options) {
  TriangulationResult result;
  const Views views = prepare(rig, observations, count, &result);
  if (views.count < 2) return result;
  return nview_on(rig, views, all_views(views), options, result);
}

TriangulationResult triangulate_robust(const CameraRig& rig, const PixelObservation* observations, int count,
                                       const TriangulationOptions& options) {
  TriangulationResult result;
  const Views views = prepare(rig, observations, count, &result);
  if (views.count < 2) return result;
  if (views.count == 2) return nview_on(rig, views, all_views(views), options, result);

  unsigned best_mask = 0;
  int best_support = 0;
  double best_cost = std::numeric_limits<double>::infinity();
  for (int i = 0; i < views.count; ++i) {
    for (int j = i + 1; j < views.count; ++j) {
      Vec3 point;
      if (!dlt(rig, views, (1u << i) | (1u << j), &point)) continue;
      unsigned mask = 0;
      int support = 0;
      double cost = 0.0;
      for (int k = 0; k < views.count; ++k) {
        const double e = reprojection_error(rig, views.view[k], point, options.min_depth);
        if (e < options.inlier_threshold_px) {
          mask |= 1u << k;
          ++support;
          cost += e * e;
        }
      }
      // The pair itself must support its own point (it may not, if the point lies behind one of them).
      if ((mask & ((1u << i) | (1u << j))) != ((1u << i) | (1u << j))) continue;
      if (support > best_support || (support == best_support && cost < best_cost)) {
        best_support = support;
        best_cost = cost;
        best_mask = mask;
      }
    }
  }
  if (best_support < 2) return result;

  TriangulationResult refined = nview_on(rig, views, best_mask, options, result);
  for (int round = 0; round < 3 && refined.ok; ++round) {
    unsigned mask = 0;
    for (int k = 0; k < views.count; ++k) {
      if (reprojection_error(rig, views.view[k], refined.point_world, options.min_depth) <
          options.inlier_threshold_px) {
        mask |= 1u << k;
      }
    }
    if (mask == best_mask || __builtin_popcount(mask) < 2) break;
    best_mask = mask;
    refined = nview_on(rig, views, best_mask, options, result);
  }
  return refined;
}

TriangulationResult triangulate_adjacent_pairs(const CameraRig& rig, const PixelObservation* observations,
                                               int count, const TriangulationOptions& options) {
  TriangulationResult result;
  const Views views = prepare(rig, observations, count, &result);
  std::array<int, kMaxTriangulationViews> view_of_camera;
  view_of_camera.fill(-1);
  for (int k = 0; k < views.count; ++k) view_of_camera[views.view[k].camera] = k;
  Vec3 sum = Vec3::Zero();
  int pairs = 0;
  unsigned mask = 0;
  for (std::size_t c = 0; c + 1 < rig.size(); ++c) {
    const int a = view_of_camera[c], b = view_of_camera[c + 1];
    if (a < 0 || b < 0) continue;
    Vec3 point;
    if (!ray_midpoint(views.view[a], views.view[b], &point)) continue;
    sum += point;
    ++pairs;
    mask |= (1u << a) | (1u << b);
  }
  if (pairs == 0) return result;
  result.ok = true;
  result.point_world = sum / pairs;
  result.iterations = pairs;  // number of pairs averaged
  fill_residuals(rig, views, mask, result.point_world, options, &result);
  return result;
}

}  // namespace tiptrack
