#include "tools/capture_tools.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <csignal>
#include <iostream>
#include <mutex>
#include <thread>

#include <unistd.h>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "capture/device_list.h"
#include "common/cli.h"
#include "common/signal_watcher.h"
#include "daemon/sources.h"
#include "replay/recorder.h"
#ifdef STEREOISP_WITH_LIBCAMERA
#include "capture/libcamera_camera.h"
#endif

namespace stereoisp {
namespace {

// Calls stop() on the source once `seconds` have passed, unless cancelled first.
class Deadline {
public:
    Deadline(double seconds, PairSource& source) {
        if (seconds <= 0) return;
        thread_ = std::thread([this, seconds, &source] {
            std::unique_lock lock(mutex_);
            if (!wake_.wait_for(lock, std::chrono::duration<double>(seconds), [this] { return cancelled_; })) {
                reached_ = true;
                source.stop();
            }
        });
    }
    ~Deadline() {
        {
            std::lock_guard lock(mutex_);
            cancelled_ = true;
        }
        wake_.notify_all();
        if (thread_.joinable()) thread_.join();
    }
    bool reached() const { return reached_; }

private:
    std::mutex mutex_;
    std::condition_variable wake_;
    bool cancelled_ = false;
    std::atomic<bool> reached_{false};
    std::thread thread_;
};

std::string fileList(const std::vector<std::filesystem::path>& files) {
    std::string text;
    for (std::size_t i = 0; i < files.size(); ++i) text += (i ? ", " : "") + files[i].string();
    return text;
}

}  // namespace

int recordCommand(int argc, char** argv) {
    std::vector<OptionSpec> options = sourceOptionSpecs();
    const std::vector<OptionSpec> own{
        {"out", "FILE", "recording to write (.sisp)"},
        {"frames", "N", "stop after N pairs (default: until the source ends or SIGINT / SIGTERM)"},
        {"duration", "S", "stop after S seconds"},
        {"rotate-size", "MB", "start a new file FILE-NNNN.sisp once one holds MB megabytes"},
        {"rotate-time", "S", "start a new file once one spans S seconds of capture time"},
        {"max-disparity", "PX", "disparity search-range hint stored in the header (default: the source's)"},
        {"log-level", "LEVEL", "trace, debug, info (default), warn, error"},
    };
    options.insert(options.end(), own.begin(), own.end());
    CommandLine cli("usage: stereoisp record --source SOURCE --out FILE [--frames N] [--duration S]\n"
                    "                        [--rotate-size MB | --rotate-time S] [camera options]\n\n"
                    "Records raw pairs from cameras (v4l2:, libcamera:) or a replay into the recording format, with\n"
                    "levels, noise model and disparity hint in the header: the input of `stereoisp noise`, and a\n"
                    "replay for stereoispd. SIGINT / SIGTERM finish the pair being written and close the file; every\n"
                    "complete record survives a kill or a full disk. A replay is copied as fast as it reads.",
                    std::move(options));
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    if (!cli.positional().empty()) throw UsageError("unexpected argument '" + cli.positional().front() + "'");
    SourceConfig config = parseSourceConfig(cli, "max");
    config.maxDisparity = static_cast<float>(cli.getNumber("max-disparity", 0, 0, 1024));
    RecorderOptions recorder;
    recorder.path = cli.get("out");
    if (recorder.path.empty()) throw UsageError("record needs --out FILE");
    const long frames = cli.getInteger("frames", 0, 0, INT64_MAX);
    const double duration = cli.getNumber("duration", 0, 0, 1e7);
    if (cli.has("rotate-size") && cli.has("rotate-time")) throw UsageError("give --rotate-size or --rotate-time, not both");
    recorder.rotateBytes = static_cast<uint64_t>(cli.getNumber("rotate-size", 0, 1, 1e7) * 1e6);
    recorder.rotateNs = static_cast<int64_t>(cli.getNumber("rotate-time", 0, 0.001, 1e7) * 1e9);
    const auto level = spdlog::level::from_str(cli.get("log-level", "info"));
    spdlog::set_default_logger(spdlog::stderr_color_mt("stereoisp-record"));
    spdlog::set_level(level);
    std::signal(SIGXFSZ, SIG_IGN);  // past a file-size limit the write fails and is named

    std::unique_ptr<PairSource> source = makeSource(config);
    SensorInfo sensor = source->sensor();
    if (config.maxDisparity > 0) sensor.maxDisparity = config.maxDisparity;
    recorder.provenance = "stereoisp record from " + source->describe();
    if (const auto* replay = dynamic_cast<const ReplaySource*>(source.get())) {
        recorder.baseHeader = replay->reader().header();
        recorder.provenance = replay->reader().header().provenance() + "; copied by stereoisp record";
    }
    PairRecorder writer(sensor, recorder);

    std::atomic<bool> signalled{false};
    SignalWatcher signals([&](int) {
        signalled = true;
        source->stop();
    });
    Deadline deadline(duration, *source);
    const bool progress = isatty(STDERR_FILENO);
    int status = 0;
    while (frames == 0 || static_cast<long>(writer.records()) < frames) {
        std::optional<RawPair> pair = source->next();
        if (!pair) break;
        try {
            writer.append(*pair);
        } catch (const std::exception& e) {
            std::cerr << "stereoisp record: " << e.what() << "; the " << writer.records()
                      << " complete record(s) written stay readable\n";
            status = 1;
            break;
        }
        if (progress && writer.records() % 10 == 0) std::cerr << "\r" << writer.records() << " pairs" << std::flush;
    }
    if (progress) std::cerr << "\n";
    source->stop();
    if (status == 0 && !signalled && !deadline.reached() && !source->error().empty()) {
        std::cerr << "stereoisp record: " << source->error() << "\n";
        status = 1;
    }
    std::cout << "recorded " << writer.records() << " pair(s) to " << fileList(writer.files())
              << (signalled ? " (stopped by signal)" : "") << "\n";
    return status;
}

int devicesCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp devices\n\n"
                    "Lists the V4L2 video nodes with their raw Bayer formats, sizes and frame rates (the values\n"
                    "--format, --width, --height and --fps take), and the cameras libcamera sees (for libcamera:ID0,ID1).",
                    {});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    auto devices = systemVideoDevices();
    std::cout << formatDeviceList(listVideoDevices(*devices));
#ifdef STEREOISP_WITH_LIBCAMERA
    try {
        auto cameras = LibcameraCameras::start();
        const auto ids = cameras->ids();
        std::cout << "libcamera: " << (ids.empty() ? "no cameras" : std::to_string(ids.size()) + " camera(s)") << "\n";
        for (std::size_t i = 0; i < ids.size(); ++i) std::cout << "  " << i << ": " << ids[i] << "\n";
    } catch (const std::exception& e) {
        std::cout << "libcamera: " << e.what() << "\n";
    }
#else
    std::cout << "libcamera: not in this build\n";
#endif
    return 0;
}

}  // namespace stereoisp
