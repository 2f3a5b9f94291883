#include "tiptrack/devices/aravis_discovery.hpp"

#include "tiptrack/devices/network_namespace.hpp"

#include <arv.h>

namespace tiptrack::devices {

std::vector<DiscoveredCamera> discover_aravis_cameras(const std::string& netns_path) {
  std::vector<DiscoveredCamera> out;
  run_in_network_namespace(netns_path, [&] {
    arv_update_device_list();
    const unsigned n = arv_get_n_devices();
    auto text = [](const char* s) { return s != nullptr ? std::string(s) : std::string(); };
    for (unsigned i = 0; i < n; ++i)
      out.push_back({text(arv_get_device_id(i)), text(arv_get_device_physical_id(i)), text(arv_get_device_address(i)),
                     text(arv_get_device_vendor(i)), text(arv_get_device_model(i)), text(arv_get_device_serial_nbr(i)),
                     text(arv_get_device_protocol(i))});
  });
  return out;
}

}  // namespace tiptrack::devices
