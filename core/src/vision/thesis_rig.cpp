#include "tiptrack/vision/thesis_rig.hpp"

#include "tiptrack/common/rotation.hpp"

#include <cmath>
#include <stdexcept>

namespace tiptrack {
namespace {

constexpr int kCameraCount = 4;
constexpr double kPixelPitch = 15e-6;  // 4.8 mm / 320 px = 3.6 mm / 240 px (assumption, see header)
constexpr int kWidth = 320, kHeight = 240;

// Table 3.
constexpr double kFocalLength[kCameraCount] = {3.865e-3, 3.8442e-3, 3.8890e-3, 3.8458e-3};
constexpr double kScaleFactor[kCameraCount] = {0.7776, 0.7775, 0.7753, 0.7776};
constexpr double kPrincipal[kCameraCount][2] = {{131.12, 130.10}, {152.74, 122.79}, {144.77, 118.23}, {136.90, 145.34}};
constexpr double kDistortion[kCameraCount][4] = {  // K_r,x  K_r,y  K_t,x  K_t,y  = k1 k2 p1 p2
    {-0.3494, 0.1511, 0.0032, -0.0030},
    {-0.3522, 0.1608, 0.0047, -0.0005},
    {-0.3567, 0.0998, -0.0024, 0.0016},
    {-0.3522, 0.0885, 0.0024, -0.0002}};
// Table 4 (world → camera), rotation vectors in rad, translations in mm.
constexpr double kTable4Rotation[kCameraCount][3] = {{1.552265, 2.255665, -0.635153},
                                                     {0.4686021, 2.889162, -0.7405382},
                                                     {0.6128003, -2.859007, 0.7741390},
                                                     {1.537200, -2.314144, 0.4821106}};
constexpr double kTable4TranslationMm[kCameraCount][3] = {{729.4870, 293.6999, 873.3399},
                                                          {385.2578, 625.1560, 840.7220},
                                                          {-61.1933, 623.1377, 851.9321},
                                                          {-365.5847, 289.6135, 848.5442}};
// Table 5 (left → right camera), rotation vectors in rad, translations in mm.
constexpr double kTable5Rotation[3][3] = {{0.02865, 0.42562, 0.76695}, {-0.03225, 0.42071, 0.63442},
                                          {0.09050, 0.42463, 0.64168}};
constexpr double kTable5TranslationMm[3][3] = {{-431.649730, -197.41507, 55.10179},
                                               {-410.24851, -147.60000, 105.27998},
                                               {-419.84660, -134.27390, 94.60045}};

void check_index(int index) {
  if (index < 0 || index >= kCameraCount) throw std::out_of_range("thesis camera index must be 0..3");
}

Mat3 rotation_from_vector(const Vec3& rotation_vector) { return quat_from_rotvec(rotation_vector).toRotationMatrix(); }

}  // namespace

CameraIntrinsics thesis_intrinsics(int index) {
  check_index(index);
  CameraIntrinsics c;
  c.fx = kFocalLength[index] * kScaleFactor[index] / kPixelPitch;  // eq. 3.2: k·f·s_u
  c.fy = kFocalLength[index] / kPixelPitch;                        // eq. 3.2: l·f
  c.skew = 0.0;
  c.cx = kPrincipal[index][0];
  c.cy = kPrincipal[index][1];
  c.k1 = kDistortion[index][0];
  c.k2 = kDistortion[index][1];
  c.p1 = kDistortion[index][2];
  c.p2 = kDistortion[index][3];
  c.k3 = 0.0;
  c.width = kWidth;
  c.height = kHeight;
  return c;
}

void thesis_table4(int index, Vec3* rotation_vector, Vec3* translation) {
  check_index(index);
  *rotation_vector = Vec3(kTable4Rotation[index][0], kTable4Rotation[index][1], kTable4Rotation[index][2]);
  *translation = 1e-3 * Vec3(kTable4TranslationMm[index][0], kTable4TranslationMm[index][1],
                             kTable4TranslationMm[index][2]);
}

std::array<ThesisStereoPair, 3> thesis_table5() {
  std::array<ThesisStereoPair, 3> pairs;
  for (int i = 0; i < 3; ++i) {
    pairs[i].left = i;
    pairs[i].right = i + 1;
    pairs[i].rotation_vector = Vec3(kTable5Rotation[i][0], kTable5Rotation[i][1], kTable5Rotation[i][2]);
    pairs[i].translation =
        1e-3 * Vec3(kTable5TranslationMm[i][0], kTable5TranslationMm[i][1], kTable5TranslationMm[i][2]);
  }
  return pairs;
}

Vec3 closest_point_to_optical_axes(const CameraRig& rig) {
  // Minimise Σ |(I − a aᵀ)(X − C)|² over X: Σ(I − a aᵀ) X = Σ(I − a aᵀ) C.
  Mat3 normal = Mat3::Zero();
  Vec3 rhs = Vec3::Zero();
  for (const RigCamera& camera : rig.cameras()) {
    const Vec3 a = camera.optical_axis();
    const Mat3 projector = Mat3::Identity() - a * a.transpose();
    normal += projector;
    rhs += projector * camera.centre();
  }
  return normal.ldlt().solve(rhs);
}

CameraRig thesis_rig() {
  std::vector<RigCamera> cameras;
  for (int i = 0; i < kCameraCount; ++i) {
    Vec3 rotation_vector, translation;
    thesis_table4(i, &rotation_vector, &translation);
    Eigen::Isometry3d T_cam_world = Eigen::Isometry3d::Identity();
    T_cam_world.linear() = rotation_from_vector(rotation_vector);
    T_cam_world.translation() = translation;
    cameras.push_back(RigCamera{"cam" + std::to_string(i + 1), CameraModel(thesis_intrinsics(i)),
                                T_cam_world.inverse(Eigen::Isometry)});
  }
  Eigen::Isometry3d T_nav_world = Eigen::Isometry3d::Identity();
  T_nav_world.linear() = Eigen::AngleAxisd(M_PI, Vec3::UnitX()).toRotationMatrix();
  return CameraRig(std::move(cameras), T_nav_world);
}

Vec3 thesis_workspace_centre() { return closest_point_to_optical_axes(thesis_rig()); }

ArcLayoutOptions thesis_layout_options() {
  const CameraRig rig = thesis_rig();
  const Vec3 centre = closest_point_to_optical_axes(rig);
  ArcLayoutOptions o;
  o.count = static_cast<int>(rig.size());
  o.spacing = M_PI / 4.0;
  o.centre = centre;
  double radius = 0.0, height = 0.0;
  Eigen::Vector2d heading = Eigen::Vector2d::Zero();
  for (const RigCamera& camera : rig.cameras()) {
    const Vec3 offset = camera.centre() - centre;
    radius += offset.head<2>().norm();
    height += offset.z();
    heading += offset.head<2>().normalized();
  }
  o.radius = radius / o.count;
  o.height = height / o.count;
  o.heading = std::atan2(heading.y(), heading.x());
  o.tilt = std::atan2(o.height, o.radius);
  o.intrinsics = rig.camera(0).model.intrinsics();
  o.T_nav_world = rig.T_nav_world();
  return o;
}

double thesis_mean_baseline() {
  const CameraRig rig = thesis_rig();
  double sum = 0.0;
  for (std::size_t i = 0; i + 1 < rig.size(); ++i) sum += (rig.camera(i + 1).centre() - rig.camera(i).centre()).norm();
  return sum / static_cast<double>(rig.size() - 1);
}

Eigen::Isometry3d T_right_left(const RigCamera& left, const RigCamera& right) {
  return right.T_world_cam.inverse(Eigen::Isometry) * left.T_world_cam;
}

}  // namespace tiptrack
