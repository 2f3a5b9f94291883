#pragma once
// Running code inside a network namespace (a path `nsenter --net=PATH` accepts, e.g. /run/netns/NAME).
//
// A socket belongs to the namespace of the thread that created it, for its whole life, and threads inherit the
// namespace of the thread that starts them. So run_in_network_namespace() runs `work` on a helper thread that
// has joined the namespace (setns(CLONE_NEWNET)): sockets it opens, and threads it starts (Aravis' stream and
// heartbeat threads, the fake camera's GVCP/GVSP thread), stay in the namespace, while the calling process
// stays where it is. An empty path runs `work` on the calling thread. Needs CAP_SYS_ADMIN for a non-empty path.
#include <functional>
#include <string>

namespace tiptrack::devices {

/// Runs work() in the namespace at `netns_path` and rethrows what it throws. Throws CameraError (kNotFound)
/// if the namespace cannot be opened or joined.
void run_in_network_namespace(const std::string& netns_path, const std::function<void()>& work);

}  // namespace tiptrack::devices
