#include "tiptrack/sim/trajectory_builders.hpp"

#include <functional>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace tiptrack::sim {
namespace {

using Builder = std::unique_ptr<Trajectory> (*)(const TrajectoryOptions&);

const std::vector<std::pair<std::string, Builder>>& registry() {
  static const std::vector<std::pair<std::string, Builder>> builders = {
      {"static", detail::make_static},
      {"pivot-roll", detail::make_pivot_roll},
      {"pivot-pitch", detail::make_pivot_pitch},
      {"pivot-cone", detail::make_pivot_cone},
      {"coning", detail::make_coning},
      {"planar-path", detail::make_planar_path},
      {"hand-3d", detail::make_hand_3d},
      {"turntable-positions", detail::make_turntable_positions},
      {"turntable-rate", detail::make_turntable_rate},
      {"turntable-steps", detail::make_turntable_steps},
  };
  return builders;
}

}  // namespace

const std::vector<std::string>& trajectory_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> out;
    for (const auto& entry : registry()) out.push_back(entry.first);
    return out;
  }();
  return names;
}

std::unique_ptr<Trajectory> make_trajectory(const std::string& name, const TrajectoryOptions& options) {
  for (const auto& entry : registry()) {
    if (entry.first == name) return entry.second(options);
  }
  std::ostringstream message;
  message << "unknown trajectory '" << name << "'; valid names:";
  for (const std::string& valid : trajectory_names()) message << ' ' << valid;
  throw std::invalid_argument(message.str());
}

void detail::require_positive(double value, const char* field) {
  if (!(value > 0.0)) {
    std::ostringstream message;
    message << field << " must be positive (got " << value << ")";
    throw std::invalid_argument(message.str());
  }
}

void detail::require_non_negative(double value, const char* field) {
  if (!(value >= 0.0)) {
    std::ostringstream message;
    message << field << " must not be negative (got " << value << ")";
    throw std::invalid_argument(message.str());
  }
}

}  // namespace tiptrack::sim
