// stereoispd: the daemon. Builds a Daemon from the command line and config file, turns
// SIGINT / SIGTERM into a clean drain and SIGHUP into a configuration re-read.
//
// Exit status: 0 the stream ended (or was stopped) normally, 1 the source failed or a
// recording was damaged (every intact pair was still published), 2 bad usage or set-up.

#include <csignal>
#include <iostream>
#include <mutex>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "common/allocator.h"
#include "common/signal_watcher.h"
#include "daemon/config.h"
#include "daemon/daemon.h"
#include "replay/recording.h"

using namespace stereoisp;

constexpr const char* kVersion = "stereoispd 0.2.0 (protocol v1, schema stereoisp.v1)";

int main(int argc, char** argv) {
    keepFreedFrameBuffers();
    std::signal(SIGPIPE, SIG_IGN);
    std::signal(SIGXFSZ, SIG_IGN);  // a recording over the file-size limit fails its write, named
    try {
        CommandLine cli = daemonCommandLine();
        if (!cli.parseOrShowHelp(argc, argv, 1, std::cout)) return 0;
        if (cli.has("version")) {
            std::cout << kVersion << "\n";
            return 0;
        }
    } catch (const UsageError& e) {
        std::cerr << "stereoispd: " << e.what() << " (see --help)\n";
        return 2;
    }
    spdlog::set_default_logger(spdlog::stderr_color_mt("stereoispd"));

    // The watcher comes first so that every later thread (ZeroMQ's included) inherits the
    // blocked signals; until the daemon exists a stop is remembered, a reload ignored.
    std::mutex daemonMutex;
    Daemon* running = nullptr;
    bool stopEarly = false;
    SignalWatcher signals(
        [&](int signal) {
            std::lock_guard lock(daemonMutex);
            if (signal == SIGHUP) {
                if (running) running->reload();
                return;
            }
            spdlog::info("{} received: draining the frames in flight", signal == SIGINT ? "SIGINT" : "SIGTERM");
            if (running) running->stop();
            else stopEarly = true;
        },
        {SIGHUP});
    try {
        Daemon daemon(std::vector<std::string>(argv + 1, argv + argc));
        {
            std::lock_guard lock(daemonMutex);
            if (stopEarly) return 0;
            running = &daemon;
        }
        struct Unregister {  // before the daemon goes, however run() ends
            std::mutex& mutex;
            Daemon*& running;
            ~Unregister() {
                std::lock_guard lock(mutex);
                running = nullptr;
            }
        } unregister{daemonMutex, running};
        return daemon.run();
    } catch (const UsageError& e) {
        spdlog::error("{}", e.what());
        return 2;
    } catch (const DamagedRecording& e) {
        spdlog::error("{}", e.what());
        return 1;  // damaged input, not a configuration error: systemd may restart
    } catch (const std::exception& e) {
        spdlog::error("{}", e.what());
        return 2;
    }
}
