#pragma once
// stereoispd as an object: the source, matcher, restorer, publisher and pipeline set up from
// the command line and config file, the control endpoint, the systemd notifications, and the
// live changes (control `set`, SIGHUP) that swap stages without dropping the stream.
//
// Thread rules: run() on one thread (it runs the pipeline's); stop(), reload() and the control
// requests from any other. Settings are guarded by one mutex; the stages take replacements
// between two pairs.

#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "common/cli.h"
#include "daemon/config.h"
#include "daemon/control.h"
#include "daemon/pipeline.h"
#include "daemon/publisher.h"
#include "daemon/service.h"
#include "isp/rectification.h"
#include "replay/recorder.h"

namespace stereoisp {

class Daemon final : public ControlHandler {
public:
    // `args`: the command line without the program name. Throws UsageError (bad usage or
    // set-up), DamagedRecording, or std::runtime_error naming what could not be set up.
    explicit Daemon(std::vector<std::string> args);
    ~Daemon() override;

    // Streams until the source ends or stop(); returns the exit status (0 ended, 1 the source
    // failed or the recording was damaged).
    int run();
    void stop();
    // SIGHUP: re-reads the config file, applies what can change live, names what cannot.
    void reload();
    v1::ControlReply handle(const v1::ControlRequest& request) override;

    const std::string& publishEndpoint() const { return publisher_->endpoint(); }
    std::string controlEndpoint() const { return control_ ? control_->endpoint() : ""; }

    // The options that can change while running (control `set`, SIGHUP).
    static const std::vector<std::string>& liveKeys();

private:
    CommandLine readCommandLine() const;  // args_ + the config file
    // Applies `next` (validated); keys that cannot change live are refused (`strict`) or kept
    // at their running values and named in the returned note.
    std::string apply(CommandLine next, bool strict);
    v1::DaemonStatus status() const;
    std::vector<v1::Setting> settings() const;
    v1::ControlReply snapshot(const std::string& directory);

    std::vector<std::string> args_;
    mutable std::mutex settingsMutex_;  // guards cli_, config_, reloads_
    CommandLine cli_;
    DaemonConfig config_;
    uint64_t reloads_ = 0;
    const std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();

    ServiceNotifier notifier_;
    std::unique_ptr<PairSource> source_;
    RecordingTee* tee_ = nullptr;  // inside source_: recording starts and stops live
    std::unique_ptr<StereoMatcher> matcher_;
    std::optional<StereoRig> rig_;
    std::unique_ptr<StereoRectifier> rectifier_;
    std::unique_ptr<Restorer> restorer_;
    std::unique_ptr<ZmqPublisher> publisher_;
    std::unique_ptr<Pipeline> pipeline_;
    std::unique_ptr<ControlServer> control_;

    mutable std::mutex statsMutex_;
    v1::PipelineStats lastStats_;
    std::atomic<int> sourceState_{0};  // 0 streaming, 1 ended, 2 failed
};

}  // namespace stereoisp
