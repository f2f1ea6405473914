#include "common/isolated_call.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <exception>

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

namespace stereoisp {
namespace {

using Kind = IsolatedCallError::Kind;

// Owns one end of the pipe.
class FileDescriptor {
public:
    explicit FileDescriptor(int fd = -1) : fd_(fd) {}
    ~FileDescriptor() { reset(); }
    FileDescriptor(const FileDescriptor&) = delete;
    FileDescriptor& operator=(const FileDescriptor&) = delete;
    int get() const { return fd_; }
    void reset() {
        if (fd_ >= 0) ::close(fd_);
        fd_ = -1;
    }

private:
    int fd_;
};

bool writeAll(int fd, const char* data, std::size_t size) {
    while (size > 0) {
        const ssize_t written = ::write(fd, data, size);
        if (written < 0 && errno == EINTR) continue;
        if (written <= 0) return false;
        data += written;
        size -= static_cast<std::size_t>(written);
    }
    return true;
}

[[noreturn]] void childMain(int fd, const std::function<std::string()>& work) {
    // A crash here is expected of bad input and reported to the parent: no core file of it.
    const rlimit noCore{0, 0};
    ::setrlimit(RLIMIT_CORE, &noCore);
    std::string message;
    char status = 'R';
    try {
        message = work();
    } catch (const std::exception& e) {
        status = 'E';
        message = e.what();
    } catch (...) {
        status = 'E';
        message = "failed with an exception that is not a std::exception";
    }
    const bool sent = writeAll(fd, &status, 1) && writeAll(fd, message.data(), message.size());
    ::_exit(sent ? 0 : 3);
}

// Waits for the child, retrying on signals; its wait status.
int reap(pid_t child) {
    int status = 0;
    while (::waitpid(child, &status, 0) < 0 && errno == EINTR) {
    }
    return status;
}

std::string describeEnd(int status) {
    if (WIFSIGNALED(status)) {
        const int signal = WTERMSIG(status);
        const char* name = ::sigabbrev_np(signal);
        return "crashed (signal " + std::to_string(signal) + (name ? std::string(", SIG") + name : std::string()) + ")";
    }
    if (WIFEXITED(status)) return "exited with status " + std::to_string(WEXITSTATUS(status)) + " before giving a result";
    return "ended without a result";
}

}  // namespace

std::string runIsolated(const std::function<std::string()>& work, std::chrono::milliseconds limit) {
    int ends[2];
    if (::pipe2(ends, O_CLOEXEC) != 0)
        throw IsolatedCallError(Kind::Failed, std::string("cannot create a pipe: ") + std::strerror(errno));
    FileDescriptor readEnd(ends[0]), writeEnd(ends[1]);
    const pid_t child = ::fork();
    if (child < 0) throw IsolatedCallError(Kind::Failed, std::string("cannot fork: ") + std::strerror(errno));
    if (child == 0) {
        readEnd.reset();
        childMain(writeEnd.get(), work);
    }
    writeEnd.reset();

    std::string received;
    const auto deadline = std::chrono::steady_clock::now() + limit;
    char buffer[1 << 16];
    for (;;) {
        const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
        if (left.count() <= 0) {
            ::kill(child, SIGKILL);
            reap(child);
            char seconds[32];
            std::snprintf(seconds, sizeof seconds, "%.1f", static_cast<double>(limit.count()) / 1000.0);
            throw IsolatedCallError(Kind::TimedOut, std::string("did not finish within ") + seconds + " s");
        }
        pollfd waitFor{readEnd.get(), POLLIN, 0};
        const int ready = ::poll(&waitFor, 1, static_cast<int>(std::min<int64_t>(left.count(), 1000)));
        if (ready < 0 && errno != EINTR) {
            ::kill(child, SIGKILL);
            reap(child);
            throw IsolatedCallError(Kind::Failed, std::string("cannot wait for the child: ") + std::strerror(errno));
        }
        if (ready <= 0) continue;
        const ssize_t got = ::read(readEnd.get(), buffer, sizeof buffer);
        if (got < 0 && errno == EINTR) continue;
        if (got <= 0) break;  // end of file: the child closed its end (exited or died)
        received.append(buffer, static_cast<std::size_t>(got));
    }
    const int status = reap(child);
    const bool cleanExit = WIFEXITED(status) && WEXITSTATUS(status) == 0;
    if (!cleanExit || received.empty()) throw IsolatedCallError(Kind::Crashed, describeEnd(status));
    if (received[0] == 'E') throw IsolatedCallError(Kind::Refused, received.substr(1));
    received.erase(0, 1);
    return received;
}

}  // namespace stereoisp
