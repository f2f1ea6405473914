#pragma once
// Plays systemd's side of sd_notify for tests: a datagram socket named by NOTIFY_SOCKET
// (and WATCHDOG_USEC when asked), collecting what the service says.

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <string>
#include <vector>

#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

namespace stereoisp::fixtures {

class NotifyListener {
public:
    // Sets NOTIFY_SOCKET (and WATCHDOG_USEC unless 0) in this process's environment, which
    // children spawned afterwards inherit; both are removed again by the destructor.
    NotifyListener(const std::string& path, long watchdogUsec) : path_(path) {
        fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
        sockaddr_un address{};
        address.sun_family = AF_UNIX;
        std::strncpy(address.sun_path, path.c_str(), sizeof address.sun_path - 1);
        ::unlink(path.c_str());
        ::bind(fd_, reinterpret_cast<sockaddr*>(&address), sizeof address);
        ::setenv("NOTIFY_SOCKET", path.c_str(), 1);
        if (watchdogUsec > 0) ::setenv("WATCHDOG_USEC", std::to_string(watchdogUsec).c_str(), 1);
    }
    ~NotifyListener() {
        ::unsetenv("NOTIFY_SOCKET");
        ::unsetenv("WATCHDOG_USEC");
        ::close(fd_);
        ::unlink(path_.c_str());
    }
    NotifyListener(const NotifyListener&) = delete;
    NotifyListener& operator=(const NotifyListener&) = delete;

    // Every message (one line each: "READY=1", "STATUS=...") that arrives within `window`.
    std::vector<std::string> receiveFor(std::chrono::milliseconds window) {
        std::vector<std::string> messages;
        const auto deadline = std::chrono::steady_clock::now() + window;
        for (;;) {
            const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
            if (left.count() <= 0) break;
            pollfd item{fd_, POLLIN, 0};
            if (::poll(&item, 1, static_cast<int>(left.count())) <= 0) break;
            char buffer[4096];
            const ssize_t size = ::recv(fd_, buffer, sizeof buffer, 0);
            if (size > 0) messages.emplace_back(buffer, static_cast<std::size_t>(size));
        }
        return messages;
    }
    // Waits at most `timeout` for a message starting with `prefix`; all received are kept in `seen`.
    // Messages after the one found stay queued for the next call.
    bool waitFor(const std::string& prefix, std::chrono::milliseconds timeout) {
        const auto deadline = std::chrono::steady_clock::now() + timeout;
        for (;;) {
            while (!pending_.empty()) {
                const std::string message = pending_.front();
                pending_.pop_front();
                seen.push_back(message);
                if (message.rfind(prefix, 0) == 0) return true;
            }
            if (std::chrono::steady_clock::now() >= deadline) return false;
            for (auto& message : receiveFor(std::chrono::milliseconds(50))) pending_.push_back(std::move(message));
        }
    }
    std::vector<std::string> seen;

private:
    std::deque<std::string> pending_;
    std::string path_;
    int fd_ = -1;
};

}  // namespace stereoisp::fixtures
