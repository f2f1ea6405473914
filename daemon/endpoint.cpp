#include "daemon/endpoint.h"

#include <cstring>
#include <stdexcept>

#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <spdlog/spdlog.h>

namespace stereoisp {

namespace {

std::string tcpHost(const std::string& endpoint) {
    const std::string rest = endpoint.substr(6);
    const auto colon = rest.rfind(':');
    std::string host = colon == std::string::npos ? rest : rest.substr(0, colon);
    if (host.size() >= 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
    return host;
}

// tcp ports must be 0..65535 (0 or * = any free one); libzmq would wrap 99999 round silently.
void checkPort(const std::string& endpoint, const char* role) {
    if (endpoint.rfind("tcp://", 0) != 0) return;
    const auto colon = endpoint.rfind(':');
    const std::string port = colon == std::string::npos ? "" : endpoint.substr(colon + 1);
    if (port == "*") return;
    if (port.empty() || port.size() > 5 || port.find_first_not_of("0123456789") != std::string::npos ||
        std::stoul(port) > 65535)
        throw std::runtime_error(std::string("cannot bind ") + role + " endpoint " + endpoint + ": port '" + port +
                                 "' is not a number from 0 to 65535");
}

// An ipc socket file that exists: a live daemon owns it (refused), or it is stale (removed).
void claimIpcPath(const std::string& endpoint, const char* role) {
    if (endpoint.rfind("ipc://", 0) != 0) return;
    const std::string path = endpoint.substr(6);
    const std::string what = std::string("cannot bind ") + role + " endpoint " + endpoint + ": ";
    struct stat info {};
    if (::lstat(path.c_str(), &info) != 0) return;
    if (!S_ISSOCK(info.st_mode)) throw std::runtime_error(what + path + " exists and is not a socket");
    sockaddr_un address {};
    address.sun_family = AF_UNIX;
    if (path.size() >= sizeof address.sun_path) return;  // libzmq will say
    std::strcpy(address.sun_path, path.c_str());
    const int probe = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    const bool live = probe >= 0 && ::connect(probe, reinterpret_cast<sockaddr*>(&address), sizeof address) == 0;
    if (probe >= 0) ::close(probe);
    if (live) throw std::runtime_error(what + "in use by another process");
    ::unlink(path.c_str());  // stale: left by a process that is gone
}

}  // namespace

bool isLocalEndpoint(const std::string& endpoint) {
    if (endpoint.rfind("ipc://", 0) == 0 || endpoint.rfind("inproc://", 0) == 0) return true;
    if (endpoint.rfind("tcp://", 0) != 0) return false;
    const std::string host = tcpHost(endpoint);
    return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

std::optional<CurveServerConfig> readCurveServerConfig(const std::string& secretFile, const std::string& clientsFile) {
    if (secretFile.empty() && clientsFile.empty()) return std::nullopt;
    if (secretFile.empty() || clientsFile.empty())
        throw std::runtime_error("CURVE needs both --curve-secret (the daemon's key, `stereoisp keygen`) and "
                                 "--curve-clients (the public keys allowed in)");
    return CurveServerConfig{readCurveKeyFile(secretFile, true), readCurveAllowedClients(clientsFile)};
}

CurveAuthenticator::CurveAuthenticator(zmq::context_t& context, std::vector<std::string> allowedClients)
    : socket_(context, zmq::socket_type::rep), allowed_(std::move(allowedClients)) {
    socket_.set(zmq::sockopt::linger, 0);
    socket_.bind("inproc://zeromq.zap.01");  // libzmq asks here about every CURVE handshake
    thread_ = std::thread([this] { serve(); });
}

CurveAuthenticator::~CurveAuthenticator() {
    stop_ = true;
    thread_.join();
}

void CurveAuthenticator::serve() {
    while (!stop_) {
        zmq::pollitem_t item{socket_.handle(), 0, ZMQ_POLLIN, 0};
        zmq::poll(&item, 1, std::chrono::milliseconds(100));
        if (!(item.revents & ZMQ_POLLIN)) continue;
        std::vector<zmq::message_t> request;
        for (;;) {
            zmq::message_t part;
            if (!socket_.recv(part, zmq::recv_flags::dontwait)) break;
            const bool more = part.more();
            request.push_back(std::move(part));
            if (!more) break;
        }
        // version, request id, domain, address, identity, mechanism, credentials...
        std::string status = "400", text = "not allowed";
        if (request.size() >= 7 && request[5].to_string() == "CURVE" && request[6].size() == 32) {
            char z85[41];
            zmq_z85_encode(z85, static_cast<const uint8_t*>(request[6].data()), 32);
            for (const auto& key : allowed_)
                if (key == z85) status = "200", text = "OK";
            if (status != "200") spdlog::warn("CURVE client {} refused: its key is not in --curve-clients", z85);
        }
        const std::string requestId = request.size() >= 2 ? request[1].to_string() : "";
        socket_.send(zmq::buffer(std::string("1.0")), zmq::send_flags::sndmore);
        socket_.send(zmq::buffer(requestId), zmq::send_flags::sndmore);
        socket_.send(zmq::buffer(status), zmq::send_flags::sndmore);
        socket_.send(zmq::buffer(text), zmq::send_flags::sndmore);
        socket_.send(zmq::buffer(std::string()), zmq::send_flags::sndmore);  // user id
        socket_.send(zmq::buffer(std::string()), zmq::send_flags::none);     // metadata
    }
}

BoundEndpoint::BoundEndpoint(zmq::context_t& context, zmq::socket_t& socket, const std::string& endpoint,
                             const char* role, const std::optional<CurveServerConfig>& curve) {
    checkPort(endpoint, role);
    if (!curve && !isLocalEndpoint(endpoint))
        throw std::runtime_error(std::string("refusing to bind ") + role + " endpoint " + endpoint +
                                 " beyond this machine without encryption: give --curve-secret and --curve-clients "
                                 "(`stereoisp keygen`), or bind 127.0.0.1 or ipc://");
    if (curve) {
        authenticator_ = std::make_unique<CurveAuthenticator>(context, curve->allowedClients);
        socket.set(zmq::sockopt::curve_server, 1);
        socket.set(zmq::sockopt::curve_secretkey, curve->server.secretKey);
        socket.set(zmq::sockopt::zap_domain, std::string("stereoispd"));
    }
    claimIpcPath(endpoint, role);
    try {
        socket.bind(endpoint);
    } catch (const zmq::error_t& e) {
        throw std::runtime_error(std::string("cannot bind ") + role + " endpoint " + endpoint + ": " + e.what());
    }
    endpoint_ = socket.get(zmq::sockopt::last_endpoint);
    if (endpoint_.rfind("ipc://", 0) == 0) {
        ipcPath_ = endpoint_.substr(6);
        // Subscribers in the socket's group (the service's RuntimeDirectory group) may connect.
        ::chmod(ipcPath_.c_str(), 0660);
    }
}

BoundEndpoint::~BoundEndpoint() {
    if (!ipcPath_.empty()) ::unlink(ipcPath_.c_str());  // no stale socket left behind
}

}  // namespace stereoisp
