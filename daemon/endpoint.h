#pragma once
// Binding the daemon's server sockets (publisher, control) safely: ports checked, an ipc path
// a live process owns refused (a stale one replaced, the own one removed at the end), and a
// non-loopback tcp address only with CURVE encryption and a list of allowed clients.
//
// Thread rules: a BoundEndpoint belongs to the thread that owns its socket; the CURVE
// authenticator answers libzmq's ZAP requests on a thread of its own.

#include <atomic>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <zmq.hpp>

#include "common/curve_keys.h"

namespace stereoisp {

struct CurveServerConfig {
    CurveKeyPair server;                      // the daemon's key pair
    std::vector<std::string> allowedClients;  // Z85 public keys; every other client is refused
};

// Reads --curve-secret and --curve-clients; nullopt when neither is set. Throws
// std::runtime_error naming the file when one is set without the other or is malformed.
std::optional<CurveServerConfig> readCurveServerConfig(const std::string& secretFile, const std::string& clientsFile);

// tcp://127.x.x.x, tcp://localhost, tcp://[::1], ipc:// and inproc:// stay on this machine.
bool isLocalEndpoint(const std::string& endpoint);

// Answers libzmq's ZAP requests for one context: CURVE clients on the list are let in.
class CurveAuthenticator {
public:
    CurveAuthenticator(zmq::context_t& context, std::vector<std::string> allowedClients);
    ~CurveAuthenticator();
    CurveAuthenticator(const CurveAuthenticator&) = delete;
    CurveAuthenticator& operator=(const CurveAuthenticator&) = delete;

private:
    void serve();
    zmq::socket_t socket_;
    std::vector<std::string> allowed_;  // Z85
    std::atomic<bool> stop_{false};
    std::thread thread_;
};

// A socket bound to an endpoint, as described at the top. `role` names it in errors
// ("publish", "control").
class BoundEndpoint {
public:
    BoundEndpoint(zmq::context_t& context, zmq::socket_t& socket, const std::string& endpoint, const char* role,
                  const std::optional<CurveServerConfig>& curve);
    ~BoundEndpoint();
    BoundEndpoint(const BoundEndpoint&) = delete;
    BoundEndpoint& operator=(const BoundEndpoint&) = delete;

    const std::string& endpoint() const { return endpoint_; }  // as bound (tcp port 0 resolved)

private:
    std::unique_ptr<CurveAuthenticator> authenticator_;
    std::string endpoint_;
    std::string ipcPath_;
};

}  // namespace stereoisp
