// stereoispd: the daemon. Sets up source, matcher, restorer and publisher from the
// configuration, runs the pipeline, and turns SIGINT/SIGTERM into a clean drain.
//
// Exit status: 0 the stream ended (or was stopped) normally, 1 the source failed or a
// recording was damaged (every intact pair was still published), 2 bad usage or set-up.

#include <csignal>
#include <functional>
#include <cstdio>
#include <iostream>
#include <pthread.h>
#include <thread>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <systemd/sd-daemon.h>

#include "common/allocator.h"
#include "common/signal_watcher.h"
#include "daemon/config.h"
#include "daemon/pipeline.h"
#include "daemon/publisher.h"
#include "isp/calibration_file.h"
#include "isp/rectification.h"
#include "replay/recording.h"

using namespace stereoisp;


int main(int argc, char** argv) {
    keepFreedFrameBuffers();
    std::signal(SIGPIPE, SIG_IGN);
    std::signal(SIGXFSZ, SIG_IGN);  // a recording over the file-size limit fails its write, named
    CommandLine cli = daemonCommandLine();
    DaemonConfig config;
    try {
        if (!cli.parseOrShowHelp(argc, argv, 1, std::cout)) return 0;
        if (cli.has("version")) {
            std::cout << "stereoispd 0.1.0 (protocol v1, schema stereoisp.v1)\n";
            return 0;
        }
        if (cli.has("config")) cli.mergeFile(cli.get("config"));
        if (!cli.positional().empty()) throw UsageError("unexpected argument '" + cli.positional().front() + "'");
        config = parseDaemonConfig(cli);
    } catch (const UsageError& e) {
        std::cerr << "stereoispd: " << e.what() << " (see --help)\n";
        return 2;
    }

    auto logger = spdlog::stderr_color_mt("stereoispd");
    spdlog::set_default_logger(logger);
    spdlog::set_level(spdlog::level::from_str(config.logLevel));

    try {
        std::unique_ptr<PairSource> source = makeSource(config);
        const SensorInfo& sensor = source->sensor();
        std::unique_ptr<StereoMatcher> matcher = makeMatcher(config, sensor);
        // A recording carries its rig; --calibration overrides it (and is the only way for cameras).
        std::optional<StereoRig> rig = sensor.rig;
        if (!config.source.calibration.empty())
            rig = readCalibration(config.source.calibration,
                                  {static_cast<int>(sensor.width), static_cast<int>(sensor.height)});
        std::unique_ptr<StereoRectifier> rectifier;
        if (rig) {
            rectifier = std::make_unique<StereoRectifier>(*rig);
            spdlog::info("calibrated rig: rectified focal {:.1f} px, baseline {:.4g} m, doffs {:.2f} px; matching on "
                         "rectified views, output in the primary's native geometry",
                         rig->focal(), rig->baseline(), rig->doffs());
        }
        std::unique_ptr<Restorer> restorer = makeRestorer(config, sensor);

        PublisherOptions publishOptions;
        publishOptions.endpoint = config.publish;
        publishOptions.sendHighWaterMark = config.sendHighWaterMark;
        publishOptions.rgb16 = config.rgb16;
        publishOptions.matcher = matcher->name();
        publishOptions.restorer = restorer->name();
        publishOptions.source = source->describe();
        if ((config.publishRectified || config.publishDepth) && !rig)
            throw UsageError("--publish-rectified and --publish-depth need a calibrated rig (--calibration, or a "
                             "recording that carries one)");
        if (rig) {
            publishOptions.camera = PublishedCamera{rig->focal(), rig->primary.P(1, 1), rig->cx(), rig->cy(),
                                                    rig->baseline(), rig->doffs(), config.frameId, true};
            const StereoRig& frame = rectifier->rig();  // the rectified frame as published
            publishOptions.rectifiedCamera = PublishedCamera{frame.focal(), frame.primary.P(1, 1), frame.cx(), frame.cy(),
                                                             frame.baseline(), frame.doffs(), config.frameId, false};
        }
        publishOptions.depth = config.publishDepth;
        publishOptions.depthFilled = config.depthFilled;
        ZmqPublisher publisher(publishOptions);

        spdlog::info("source {}: {}x{} {}, black {} white {}, noise a={:.3g} b={:.3g}", source->describe(),
                     sensor.width, sensor.height, sensor.format.toString(), sensor.blackLevel, sensor.whiteLevel,
                     sensor.noise.a, sensor.noise.b);
        if (sensor.colour)
            spdlog::info("linear raw: white balance {} ({:.3f}, {:.3f}, {:.3f}), colour matrix to sRGB, gamma and tone",
                         config.whiteBalance == "auto" ? "automatic, from" : "fixed", sensor.colour->whiteBalance[0],
                         sensor.colour->whiteBalance[1], sensor.colour->whiteBalance[2]);
        if (sensor.noise.isClean() && config.restorer != "bilinear")
            spdlog::warn("noise model a=0 b=0: {} will treat the frames as noise-free (no denoising, and the views "
                         "fuse only where they agree exactly); calibrate with `stereoisp noise RECORDING` and set "
                         "noise-a / noise-b",
                         restorer->name());
        spdlog::info("matcher {} (range {} px), restorer {}, publishing on {}", matcher->name(),
                     matcher->maxDisparity(), restorer->name(), publisher.endpoint());

        PipelineOptions options;
        options.overflow = overflowPolicy(config, *source);
        options.statsInterval = std::chrono::milliseconds(config.statsIntervalMs);
        options.threads = config.threads;
        options.rectifier = rectifier.get();
        options.rectifiedOutput = config.publishRectified;
        Pipeline pipeline(*source, *matcher, *restorer, publisher, options);

        SignalWatcher signals([&](int signal) {
            spdlog::info("{} received: draining the frames in flight", signal == SIGINT ? "SIGINT" : "SIGTERM");
            sd_notify(0, "STOPPING=1");
            pipeline.stop();
        });

        if (config.waitSubscribers > 0) {
            spdlog::info("waiting up to {} s for {} subscriber(s)", config.waitTimeoutS, config.waitSubscribers);
            const int joined = publisher.waitForSubscribers(config.waitSubscribers,
                                                            static_cast<int>(config.waitTimeoutS * 1000));
            if (joined < config.waitSubscribers)
                spdlog::warn("only {} of {} subscriber(s) joined; starting anyway", joined, config.waitSubscribers);
            // A subscription is registered before the connection is fully usable on every
            // transport; a short pause keeps the first frames from racing it.
            std::this_thread::sleep_for(std::chrono::milliseconds(100));
        }
        sd_notify(0, "READY=1");
        const std::string error = pipeline.run();
        if (!error.empty()) {
            spdlog::error("{}", error);
            std::cerr << "stereoispd: " << error << "\n";
            return 1;
        }
        spdlog::info("stream ended");
        return 0;
    } catch (const UsageError& e) {
        std::cerr << "stereoispd: " << e.what() << "\n";
        return 2;
    } catch (const DamagedRecording& e) {
        std::cerr << "stereoispd: " << e.what() << "\n";
        return 1;  // damaged input, not a configuration error: systemd may restart
    } catch (const std::exception& e) {
        std::cerr << "stereoispd: " << e.what() << "\n";
        return 2;
    }
}
