#pragma once
// The control endpoint: a ZeroMQ REP socket that answers stereoisp.v1.ControlRequest with
// ControlReply (status, get / set settings, start / stop recording, snapshot). Bound like the
// publisher (loopback or ipc unless CURVE keys are given).
//
// Thread rules: the server owns its socket and runs the handler on its own thread, one
// request at a time; the handler must be safe against the pipeline's threads.

#include <atomic>
#include <memory>
#include <string>
#include <thread>

#include <zmq.hpp>

#include "daemon/endpoint.h"
#include "stereoisp/v1/control.pb.h"

namespace stereoisp {

class ControlHandler {
public:
    virtual ~ControlHandler() = default;
    virtual v1::ControlReply handle(const v1::ControlRequest& request) = 0;
};

class ControlServer {
public:
    // Throws std::runtime_error naming the endpoint when it cannot be bound.
    ControlServer(const std::string& endpoint, const std::optional<CurveServerConfig>& curve, ControlHandler& handler);
    ~ControlServer();
    ControlServer(const ControlServer&) = delete;
    ControlServer& operator=(const ControlServer&) = delete;

    const std::string& endpoint() const { return bound_->endpoint(); }

private:
    void serve();
    ControlHandler& handler_;
    zmq::context_t context_;
    zmq::socket_t socket_;
    std::unique_ptr<BoundEndpoint> bound_;
    std::atomic<bool> stop_{false};
    std::thread thread_;
};

// The client side (`stereoisp ctl`): one request, its reply, or std::runtime_error when no
// reply came within `timeoutMs` or it could not be decoded.
v1::ControlReply sendControlRequest(const std::string& endpoint, const v1::ControlRequest& request, int timeoutMs,
                                    const std::string& serverKey = "", const CurveKeyPair* clientKeys = nullptr);

}  // namespace stereoisp
