#pragma once
// Runs the real executables from tests: posix_spawn, output captured to files, bounded waits.

#include <chrono>
#include <csignal>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <spawn.h>
#include <string>
#include <sys/wait.h>
#include <thread>
#include <vector>

extern char** environ;

namespace stereoisp::fixtures {

struct ProcessResult {
    int status = -1;  // exit status, or 128 + signal
    bool timedOut = false;
    std::string out, err;
};

class ChildProcess {
public:
    ChildProcess(const std::vector<std::string>& args, const std::filesystem::path& logStem)
        : outPath_(logStem.string() + ".out"), errPath_(logStem.string() + ".err") {
        posix_spawn_file_actions_t actions;
        posix_spawn_file_actions_init(&actions);
        posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
        posix_spawn_file_actions_addopen(&actions, 1, outPath_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        posix_spawn_file_actions_addopen(&actions, 2, errPath_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        std::vector<char*> argv;
        for (const auto& arg : args) argv.push_back(const_cast<char*>(arg.c_str()));
        argv.push_back(nullptr);
        if (posix_spawn(&pid_, argv[0], &actions, nullptr, argv.data(), environ) != 0) pid_ = -1;
        posix_spawn_file_actions_destroy(&actions);
    }
    ~ChildProcess() {
        if (pid_ > 0 && !reaped_) {
            ::kill(pid_, SIGKILL);
            ::waitpid(pid_, nullptr, 0);
        }
    }
    ChildProcess(const ChildProcess&) = delete;
    ChildProcess& operator=(const ChildProcess&) = delete;

    bool started() const { return pid_ > 0; }
    void signal(int sig) { if (pid_ > 0 && !reaped_) ::kill(pid_, sig); }

    // Waits at most `timeout`; a process still running then is killed and reported timedOut.
    ProcessResult wait(std::chrono::seconds timeout) {
        ProcessResult result;
        const auto deadline = std::chrono::steady_clock::now() + timeout;
        int status = 0;
        while (!reaped_) {
            const pid_t done = ::waitpid(pid_, &status, WNOHANG);
            if (done == pid_) {
                reaped_ = true;
                break;
            }
            if (std::chrono::steady_clock::now() > deadline) {
                result.timedOut = true;
                ::kill(pid_, SIGKILL);
                ::waitpid(pid_, &status, 0);
                reaped_ = true;
                break;
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(10));
        }
        result.status = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        result.out = slurp(outPath_);
        result.err = slurp(errPath_);
        return result;
    }

private:
    static std::string slurp(const std::string& path) {
        std::ifstream in(path);
        return std::string(std::istreambuf_iterator<char>(in), {});
    }
    std::string outPath_, errPath_;
    pid_t pid_ = -1;
    bool reaped_ = false;
};

inline ProcessResult runProcess(const std::vector<std::string>& args, const std::filesystem::path& logStem,
                                std::chrono::seconds timeout = std::chrono::seconds(120)) {
    ChildProcess child(args, logStem);
    return child.wait(timeout);
}

}  // namespace stereoisp::fixtures
