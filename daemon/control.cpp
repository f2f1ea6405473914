#include "daemon/control.h"

#include <spdlog/spdlog.h>

namespace stereoisp {

namespace {
constexpr int64_t kMaxRequestBytes = 64 * 1024;  // a request is a key, a value or a path
}

ControlServer::ControlServer(const std::string& endpoint, const std::optional<CurveServerConfig>& curve,
                             ControlHandler& handler)
    : handler_(handler), context_(1), socket_(context_, zmq::socket_type::rep) {
    socket_.set(zmq::sockopt::linger, 0);
    socket_.set(zmq::sockopt::maxmsgsize, kMaxRequestBytes);
    bound_ = std::make_unique<BoundEndpoint>(context_, socket_, endpoint, "control", curve);
    thread_ = std::thread([this] { serve(); });
}

ControlServer::~ControlServer() {
    stop_ = true;
    thread_.join();
    socket_.close();
    bound_.reset();
}

void ControlServer::serve() {
    while (!stop_) {
        zmq::pollitem_t item{socket_.handle(), 0, ZMQ_POLLIN, 0};
        zmq::poll(&item, 1, std::chrono::milliseconds(100));
        if (!(item.revents & ZMQ_POLLIN)) continue;
        zmq::message_t message;
        if (!socket_.recv(message, zmq::recv_flags::dontwait)) continue;
        while (message.more()) {  // a REQ request is one frame; drop any extra ones
            zmq::message_t extra;
            if (!socket_.recv(extra, zmq::recv_flags::dontwait)) break;
            message.rebuild(0);
            if (!extra.more()) break;
        }
        v1::ControlRequest request;
        v1::ControlReply reply;
        if (!request.ParseFromArray(message.data(), static_cast<int>(message.size())) ||
            request.command_case() == v1::ControlRequest::COMMAND_NOT_SET) {
            reply.set_ok(false);
            reply.set_error("not a stereoisp.v1.ControlRequest");
        } else {
            try {
                reply = handler_.handle(request);
            } catch (const std::exception& e) {
                reply.Clear();
                reply.set_ok(false);
                reply.set_error(e.what());
            }
        }
        reply.set_schema_version(v1::SCHEMA_VERSION_1);
        socket_.send(zmq::buffer(reply.SerializeAsString()), zmq::send_flags::none);
    }
}

v1::ControlReply sendControlRequest(const std::string& endpoint, const v1::ControlRequest& request, int timeoutMs,
                                    const std::string& serverKey, const CurveKeyPair* clientKeys) {
    zmq::context_t context(1);
    zmq::socket_t socket(context, zmq::socket_type::req);
    socket.set(zmq::sockopt::linger, 0);
    if (!serverKey.empty() && clientKeys) applyCurveClient(socket, serverKey, *clientKeys);
    try {
        socket.connect(endpoint);
    } catch (const zmq::error_t& e) {
        throw std::runtime_error("cannot connect to " + endpoint + ": " + e.what());
    }
    socket.send(zmq::buffer(request.SerializeAsString()), zmq::send_flags::none);
    zmq::pollitem_t item{socket.handle(), 0, ZMQ_POLLIN, 0};
    zmq::poll(&item, 1, std::chrono::milliseconds(timeoutMs));
    zmq::message_t message;
    if (!(item.revents & ZMQ_POLLIN) || !socket.recv(message, zmq::recv_flags::dontwait))
        throw std::runtime_error("no reply from " + endpoint + " within " + std::to_string(timeoutMs) +
                                 " ms (is stereoispd running with --control there?)");
    v1::ControlReply reply;
    if (!reply.ParseFromArray(message.data(), static_cast<int>(message.size())))
        throw std::runtime_error("the reply from " + endpoint + " is not a stereoisp.v1.ControlReply");
    return reply;
}

}  // namespace stereoisp
