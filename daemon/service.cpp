#include "daemon/service.h"

#include <cstdio>

#include <spdlog/spdlog.h>
#include <systemd/sd-daemon.h>

namespace stereoisp {

ServiceNotifier::ServiceNotifier() {
    uint64_t usec = 0;
    if (sd_watchdog_enabled(0, &usec) > 0) period_ = std::chrono::microseconds(usec);
}

ServiceNotifier::~ServiceNotifier() {
    {
        std::lock_guard lock(mutex_);
        stop_ = true;
    }
    wake_.notify_all();
    if (watchdog_.joinable()) watchdog_.join();
}

void ServiceNotifier::notify(const std::string& state) { sd_notify(0, state.c_str()); }
void ServiceNotifier::ready() { notify("READY=1"); }
void ServiceNotifier::reloading() { notify("RELOADING=1"); }
void ServiceNotifier::stopping() { notify("STOPPING=1"); }
void ServiceNotifier::status(const std::string& text) { notify("STATUS=" + text); }

void ServiceNotifier::startWatchdog(std::function<std::string()> unhealthy) {
    if (period_.count() == 0 || watchdog_.joinable()) return;
    spdlog::info("systemd watchdog: {} ms; pinging while no stage is stuck", period_.count() / 1000);
    watchdog_ = std::thread([this, unhealthy = std::move(unhealthy)] {
        bool reported = false;
        std::unique_lock lock(mutex_);
        while (!stop_) {
            const std::string problem = unhealthy();
            if (problem.empty()) {
                notify("WATCHDOG=1");
                reported = false;
            } else if (!reported) {
                spdlog::error("watchdog: {}; no longer telling systemd we are alive", problem);
                notify("STATUS=stalled: " + problem);
                reported = true;
            }
            wake_.wait_for(lock, period_ / 2, [this] { return stop_; });
        }
    });
}

std::string statusLine(const PipelineSnapshot& stats) {
    char line[256];
    std::snprintf(line, sizeof line, "%.1f fps, latency p50 %.0f ms p99 %.0f ms, %llu pairs, %llu dropped, %llu failed",
                  stats.fps, stats.latency.p50Ms, stats.latency.p99Ms, static_cast<unsigned long long>(stats.published),
                  static_cast<unsigned long long>(stats.dropped), static_cast<unsigned long long>(stats.failed));
    return line;
}

}  // namespace stereoisp
