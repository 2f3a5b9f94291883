#pragma once
// The `thesis` rig preset: the four IR-CCD cameras of thesis §3.3 on their semicircle, from Tables 1, 3, 4, 5.
//
// Sources and assumptions (docs/vision.md repeats them):
//  - Table 3 gives f (mm), the image scale factor s_u, the principal point (px), radial α_x, α_y (k1, k2) and
//    tangential β_x, β_y (p1, p2) coefficients, skew 0; k3 = 0 (the MATLAB toolbox default).
//  - The image size is not stated. The principal points (131–153, 118–145 px) put the image centre near
//    (160, 120), so the preset assumes 320×240 images (an NTSC field digitised at half width). The 4.8×3.6 mm
//    sensor of Table 1 then has an effective pixel pitch p = 15 µm in both directions, and, literally by
//    eq. 3.2, fx = k·f·s_u = f·s_u / p and fy = l·f = f / p (camera 1: fx = 200.4 px, fy = 257.7 px).
//  - Table 4 is the source of the camera poses. Its rotation and translation vectors are the MATLAB toolbox's
//    (omc, Tc): they map world to camera, P_c = R(om)·P_w + T (the camera centres −Rᵀ·T are ≈ 0.9–1.05 m above
//    the board and the optical axes point back at it; the other reading puts the cameras below the board).
//    T_world_cam is their inverse. mm are converted to m.
//  - Table 5 (pairwise stereo) is *not* used for the poses. Its rotations agree with R_{i+1}·R_iᵀ from Table 4
//    to ≈ 0.006 rad, i.e. Table 5 maps the left (lower-numbered) camera's frame to the right one's (the
//    toolbox's om, T), despite the caption. Its translations do not agree: their norms are 448–478 mm while
//    the camera centres of Table 4 are 394–405 mm apart. (Coincidentally the norms match |T_{i+1} − T_i| of
//    Table 4 to 2 mm.) tests: test_rig_thesis.cpp.
//  - World frame: the board of §3.1.5, z towards the cameras (up). The thesis aligns it with the navigation
//    frame; for a NED navigation frame the preset sets T_nav_world = rotation of π about x (x stays, y and z
//    flip so that z points down), zero translation.
//  - Workspace centre: the point closest (least squares) to the four optical axes, (0.136, −0.600, 0.239) m
//    in the world frame, about 0.24 m above the board.
#include "tiptrack/vision/camera_rig.hpp"
#include "tiptrack/vision/rig_layout.hpp"

#include <array>

namespace tiptrack {

struct ThesisStereoPair {
  int left = 0, right = 1;  ///< camera indices (0-based)
  Vec3 rotation_vector;     ///< Table 5, rad
  Vec3 translation;         ///< Table 5, m
};

/// Table 3 intrinsics of camera `index` (0..3) under the assumptions above.
CameraIntrinsics thesis_intrinsics(int index);
/// Table 4 of camera `index` as printed: rotation vector (rad) and translation (m), P_c = R·P_w + T.
void thesis_table4(int index, Vec3* rotation_vector, Vec3* translation);
/// The three adjacent pairs of Table 5.
std::array<ThesisStereoPair, 3> thesis_table5();
/// Least-squares meeting point of the optical axes of the rig's cameras (world frame).
Vec3 closest_point_to_optical_axes(const CameraRig& rig);
/// The preset. T_nav_world as documented above.
CameraRig thesis_rig();
/// The preset's workspace centre (closest_point_to_optical_axes(thesis_rig())).
Vec3 thesis_workspace_centre();
/// Layout options that reproduce the preset's geometry with the generator: centre = thesis_workspace_centre(),
/// radius / height = mean horizontal distance / height of the four camera centres from it, heading = their
/// mean azimuth, tilt aiming at the centre, camera 1's intrinsics, spacing π/4 (eq. 3.1), the preset's
/// T_nav_world. make_line_rig(options, mean adjacent distance) is the straight line of thesis Fig. 28.
ArcLayoutOptions thesis_layout_options();
/// Mean distance between adjacent camera centres of the preset (≈ 0.398 m).
double thesis_mean_baseline();
/// Pose of camera `right` in camera `left`'s frame inverted the toolbox way: maps left-camera coordinates to
/// right-camera coordinates, P_r = R·P_l + t (the convention of Table 5's numbers).
Eigen::Isometry3d T_right_left(const RigCamera& left, const RigCamera& right);

}  // namespace tiptrack
