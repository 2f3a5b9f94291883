#pragma once
// Aravis' device discovery (every enabled interface: GigE Vision broadcast discovery on each IPv4 interface,
// USB3 Vision enumeration), optionally inside a network namespace: what `arv-tool-0.8` lists.
#include <string>
#include <vector>

namespace tiptrack::devices {

struct DiscoveredCamera {
  std::string id, physical_id, address, vendor, model, serial_number, protocol;
};

std::vector<DiscoveredCamera> discover_aravis_cameras(const std::string& netns_path = "");

}  // namespace tiptrack::devices
