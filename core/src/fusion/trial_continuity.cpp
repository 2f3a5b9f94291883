#include "tiptrack/fusion/trial_continuity.hpp"

#include <algorithm>
#include <cmath>

namespace tiptrack::trial {

TrialContinuity trial_continuity(const std::vector<double>& t_s, const std::vector<double>& tip_error_m,
                                 const std::vector<unsigned char>& alarm,
                                 const std::vector<CameraOcclusion>& occlusions, const ContinuityOptions& options) {
  TrialContinuity c;
  const std::size_t n = std::min({t_s.size(), tip_error_m.size(), alarm.size()});
  const auto normal = [&](double t) {
    if (t < options.settle_s) return false;
    for (const CameraOcclusion& o : occlusions) {
      if (t >= o.start_s && t < o.end_s + options.recovery_s) return false;
    }
    return true;
  };
  std::int64_t normal_epochs = 0, normal_alarm_epochs = 0;
  std::vector<double> changes;
  bool in_false = false;   // inside an episode raised during normal running
  bool over_in_episode = false;
  double episode_start = 0.0, episode_normal_s = 0.0;
  auto close_episode = [&](double end_t) {
    if (!over_in_episode) {
      ++c.false_episodes;
      c.false_episode_durations_s.push_back(end_t - episode_start);
      c.false_alarm_s += episode_normal_s;
    }
    in_false = false;
  };
  for (std::size_t i = 0; i < n; ++i) {
    const double t = t_s[i];
    const double h = i + 1 < n ? t_s[i + 1] - t : (i > 0 ? t - t_s[i - 1] : 0.0);
    const bool up = alarm[i] != 0;
    const bool was_up = i > 0 && alarm[i - 1] != 0;
    const bool over = !(tip_error_m[i] <= options.limit_m);
    if (over && !up) ++c.missed_samples;
    const bool is_normal = normal(t);
    if (is_normal) {
      ++normal_epochs;
      c.normal_running_s += h;
      if (up) ++normal_alarm_epochs;
      if (i > 0 && up != was_up) changes.push_back(t);
    }
    if (in_false) {
      if (!up) close_episode(t);
      else {
        over_in_episode = over_in_episode || over;
        if (is_normal) episode_normal_s += h;
      }
    } else if (up && !was_up && is_normal) {
      in_false = true;
      over_in_episode = over;
      episode_start = t;
      episode_normal_s = h;
    }
  }
  if (in_false && n > 0) close_episode(t_s[n - 1]);
  c.alarm_share = normal_epochs > 0 ? static_cast<double>(normal_alarm_epochs) / normal_epochs : 0.0;
  c.false_episodes_per_minute = c.normal_running_s > 0.0 ? c.false_episodes / (c.normal_running_s / 60.0) : 0.0;
  if (!c.false_episode_durations_s.empty()) {
    c.shortest_false_episode_s = *std::min_element(c.false_episode_durations_s.begin(), c.false_episode_durations_s.end());
    c.longest_false_episode_s = *std::max_element(c.false_episode_durations_s.begin(), c.false_episode_durations_s.end());
  }
  c.state_changes = static_cast<int>(changes.size());
  std::size_t first = 0;
  for (std::size_t j = 0; j < changes.size(); ++j) {
    if (j > 0) c.shortest_state_interval_s = std::min(c.shortest_state_interval_s, changes[j] - changes[j - 1]);
    while (changes[j] - changes[first] >= 1.0 - 1e-9) ++first;
    c.max_state_changes_per_second = std::max(c.max_state_changes_per_second, static_cast<int>(j - first + 1));
  }
  return c;
}

}  // namespace tiptrack::trial
