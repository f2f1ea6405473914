#include "tools/capture_tools.h"

#include <atomic>
#include <cstdio>
#include <chrono>
#include <condition_variable>
#include <csignal>
#include <iostream>
#include <mutex>
#include <thread>

#include <unistd.h>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <opencv2/calib3d.hpp>

#include "capture/device_list.h"
#include "isp/calibration_file.h"
#include "isp/colour_tuning.h"
#include "isp/rectification.h"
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
                    "--format, --width, --height and --fps take), the cameras libcamera sees (for libcamera:ID0,ID1)\n"
                    "and the sensors with a colour tuning installed (for --tuning).",
                    {});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    auto devices = systemVideoDevices();
    std::cout << formatDeviceList(listVideoDevices(*devices)) << formatSubdeviceList(*devices);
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
    const std::vector<std::string> tunings = installedTunings();
    std::cout << "sensor tunings (--tuning): ";
    if (tunings.empty()) std::cout << "none installed (apt-get install libcamera-ipa)\n";
    for (std::size_t i = 0; i < tunings.size(); ++i) std::cout << tunings[i] << (i + 1 < tunings.size() ? ", " : "\n");
    return 0;
}

int rigCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp rig --out FILE [--ros LEFT,RIGHT] [--size WxH] [--focal F] [--k1 K] [--rotation DEG]\n"
                    "                     [--focal-difference F] [--baseline M] [--margin PX]\n\n"
                    "Writes the calibration of a realistic, unrectified rig (lens distortion, relative rotation, focal\n"
                    "difference, principal points off centre) around a rectified model, for `synth --calibration` and\n"
                    "`eval --calibration`: test data with a known answer. The rectified canvas (the dataset image the\n"
                    "rig's projection matrices refer to) is the sensor size plus the margin on every side.",
                    {{"out", "FILE", "OpenCV stereo calibration to write (.yaml or .xml)"},
                     {"ros", "LEFT,RIGHT", "also write the ROS camera_info pair"},
                     {"size", "WxH", "native sensor size (default 312x248: its canvas fits every val scene)"},
                     {"focal", "F", "rectified focal length, pixels (default 700)"},
                     {"k1", "K", "radial distortion of the primary; the secondary's is 0.9 K (default -0.2)"},
                     {"rotation", "DEG", "rotation between the two cameras, degrees (default 1.5)"},
                     {"focal-difference", "F", "relative focal difference between the cameras (default 0.01)"},
                     {"baseline", "M", "metres (default 0.1)"},
                     {"margin", "PX", "rectified canvas margin on each side (default 14)"}});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    const std::string out = cli.get("out");
    if (out.empty()) throw UsageError("rig needs --out FILE");
    unsigned w = 312, h = 248;
    if (cli.has("size") && (!parseWxH(cli.get("size"), w, h) || w < 16 || h < 16 ||
                            w % 2 || h % 2))
        throw UsageError("--size must be WxH, even, at least 16x16, got '" + cli.get("size") + "'");
    const double f = cli.getNumber("focal", 700, 10, 1e5);
    const double k1 = cli.getNumber("k1", -0.2, -2, 2);
    const double angle = cli.getNumber("rotation", 1.5, 0, 20);
    const double df = cli.getNumber("focal-difference", 0.01, 0, 0.5);
    const double baseline = cli.getNumber("baseline", 0.1, 1e-4, 100);
    const double margin = cli.getNumber("margin", 14, 0, 1000);
    const cv::Size size(static_cast<int>(w), static_cast<int>(h));
    RealisticRigOptions options;
    options.size = {static_cast<int>(w), static_cast<int>(h)};
    options.focal = f;
    options.k1 = k1;
    options.rotationDeg = angle;
    options.focalDifference = df;
    options.baseline = baseline;
    options.margin = margin;
    const StereoRig rig = realisticRig(options);
    writeOpenCvCalibration(rig, out);
    if (cli.has("ros")) {
        const std::string ros = cli.get("ros");
        const auto comma = ros.find(',');
        if (comma == std::string::npos) throw UsageError("--ros needs LEFT,RIGHT");
        writeRosCalibration(rig, ros.substr(0, comma), ros.substr(comma + 1));
    }
    cv::Mat relative;
    cv::Rodrigues(cv::Mat(*rig.R), relative);  // as written
    const cv::Size canvas = rectifiedCanvas(rig);
    double outside = 0;
    for (int camera = 0; camera < 2; ++camera) {
        cv::Mat inside;
        nativeFromRectified(cv::Mat(canvas, CV_32FC1, cv::Scalar(1)), rig, camera, false, &inside);
        outside = std::max(outside, 1.0 - cv::countNonZero(inside) / static_cast<double>(inside.total()));
    }
    std::printf("wrote %s: %ux%u sensor, rectified canvas %dx%d, f %.1f px (%.2f %% apart), k1 %.3g, %.2f degrees between "
                "the cameras, baseline %.3g m; %.2f %% of native pixels see beyond the canvas\n",
                out.c_str(), w, h, canvas.width, canvas.height, f, 100 * df, k1, cv::norm(relative) * 180 / CV_PI, baseline,
                100 * outside);
    return 0;
}

}  // namespace stereoisp
