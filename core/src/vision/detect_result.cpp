// Detection result helpers (detect_result.hpp).
#include "tiptrack/vision/detect_result.hpp"

#include <algorithm>
#include <cmath>

namespace tiptrack::vision {

const char* to_string(DetectionStatus status) {
  switch (status) {
    case DetectionStatus::kFound: return "found";
    case DetectionStatus::kLowContrast: return "low_contrast";
    case DetectionStatus::kNoBoundary: return "no_boundary";
    case DetectionStatus::kTruncated: return "truncated";
    case DetectionStatus::kFluxDrop: return "flux_drop";
    case DetectionStatus::kFluxJump: return "flux_jump";
    case DetectionStatus::kNotTracked: return "not_tracked";
    case DetectionStatus::kBlended: return "blended";
    case DetectionStatus::kAsymmetric: return "asymmetric";
    case DetectionStatus::kClutter: return "clutter";
  }
  return "unknown";
}

cv::Rect centred_window(const Vec2& centre, cv::Size size, cv::Size image_size) {
  const int w = std::min(size.width, image_size.width), h = std::min(size.height, image_size.height);
  int x = static_cast<int>(std::lround(centre.x())) - w / 2;
  int y = static_cast<int>(std::lround(centre.y())) - h / 2;
  x = std::clamp(x, 0, image_size.width - w);
  y = std::clamp(y, 0, image_size.height - h);
  return cv::Rect(x, y, w, h);
}

}  // namespace tiptrack::vision
