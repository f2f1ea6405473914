#pragma once
// The daemon's side of systemd's notification protocol (sd_notify): READY=1 once the source
// streams, STATUS= with fps, latency and drops, WATCHDOG=1 while the pipeline is healthy,
// RELOADING=1 around a SIGHUP, STOPPING=1 on the way out. Without NOTIFY_SOCKET (not run by
// systemd) every call does nothing.
//
// Thread rules: the notify calls may come from any thread; the watchdog pings from its own.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "daemon/pipeline.h"

namespace stereoisp {

class ServiceNotifier {
public:
    ServiceNotifier();
    ~ServiceNotifier();
    ServiceNotifier(const ServiceNotifier&) = delete;
    ServiceNotifier& operator=(const ServiceNotifier&) = delete;

    void ready();
    void reloading();
    void stopping();
    void status(const std::string& text);

    // systemd's WatchdogSec (WATCHDOG_USEC); zero when it asked for no watchdog.
    std::chrono::microseconds watchdogPeriod() const { return period_; }
    // Pings WATCHDOG=1 every half period while `unhealthy()` returns ""; once it names a
    // problem (a stalled stage) the pings stop, logged once, and systemd restarts the service.
    void startWatchdog(std::function<std::string()> unhealthy);

private:
    void notify(const std::string& state);
    std::chrono::microseconds period_{0};
    std::mutex mutex_;
    std::condition_variable wake_;
    bool stop_ = false;
    std::thread watchdog_;
};

// "12.3 fps, latency p50 45 ms p99 80 ms, 1024 pairs, 3 dropped, 0 failed" for STATUS=.
std::string statusLine(const PipelineSnapshot& stats);

}  // namespace stereoisp
