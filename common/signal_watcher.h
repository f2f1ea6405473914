#pragma once
// Turns SIGINT / SIGTERM (and any other signals asked for, e.g. SIGHUP) into a callback on a thread of its own, so the rest of the program
// never runs in a signal handler. Construct it before starting other threads: they inherit
// the blocked mask, so the signals reach only the watcher.

#include <csignal>
#include <functional>
#include <initializer_list>
#include <pthread.h>
#include <thread>

namespace stereoisp {

class SignalWatcher {
public:
    explicit SignalWatcher(std::function<void(int)> onSignal, std::initializer_list<int> also = {}) {
        sigemptyset(&set_);
        sigaddset(&set_, SIGINT);
        sigaddset(&set_, SIGTERM);
        for (int signal : also) sigaddset(&set_, signal);
        sigaddset(&set_, SIGUSR1);  // internal: wakes the watcher at shutdown
        pthread_sigmask(SIG_BLOCK, &set_, nullptr);
        thread_ = std::thread([this, onSignal = std::move(onSignal)] {
            for (;;) {
                int signal = 0;
                if (sigwait(&set_, &signal) != 0 || signal == SIGUSR1) return;
                onSignal(signal);
            }
        });
    }
    ~SignalWatcher() {
        pthread_kill(thread_.native_handle(), SIGUSR1);
        thread_.join();
    }
    SignalWatcher(const SignalWatcher&) = delete;
    SignalWatcher& operator=(const SignalWatcher&) = delete;

private:
    sigset_t set_;
    std::thread thread_;
};

}  // namespace stereoisp
