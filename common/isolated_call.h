#pragma once
// Runs work in a forked child process, so that a defect in a third-party library the work
// calls (a crash, a fortify abort, a hang) becomes an error the caller can name instead of the
// end of the caller's process. The child hands back bytes through a pipe.
//
// Thread rules: fork copies only the calling thread, so the work must not wait on other
// threads of the parent or on locks they may hold (decoding a buffer it owns is fine; glibc's
// malloc is reset for the child). The same holds for thread pools: a child of a process that
// already ran OpenMP regions (LibRaw is built with OpenMP) may wait forever in its own, which
// the time limit then names. `stereoisp import` decodes before anything else runs. The child
// leaves by _exit: no destructor, atexit handler or stdio buffer of the parent runs or flushes
// twice.

#include <chrono>
#include <functional>
#include <stdexcept>
#include <string>

namespace stereoisp {

class IsolatedCallError : public std::runtime_error {
public:
    enum class Kind {
        Refused,   // the work threw: what() is its message
        Crashed,   // the child died by a signal or exited without a result
        TimedOut,  // the child ran past the limit and was killed
        Failed,    // no child could be started (fork or pipe failed)
    };
    IsolatedCallError(Kind kind, const std::string& what) : std::runtime_error(what), kind_(kind) {}
    Kind kind() const { return kind_; }

private:
    Kind kind_;
};

// The bytes `work` returned in the child, or IsolatedCallError. An exception the work throws
// comes back as Kind::Refused with its message.
std::string runIsolated(const std::function<std::string()>& work, std::chrono::milliseconds limit);

}  // namespace stereoisp
