#include "clients/subscriber.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <ostream>
#include <set>
#include <stdexcept>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "proto/image_message.h"

namespace stereoisp {

FrameSubscriber::FrameSubscriber(const std::string& endpoint, const CurveClientKeys& curve)
    : context_(1), socket_(context_, zmq::socket_type::sub) {
    socket_.set(zmq::sockopt::rcvhwm, 64);
    if (!curve.serverPublicKey.empty()) applyCurveClient(socket_, curve.serverPublicKey, curve.client);
    for (const char* topic : {"rgb", "disparity", "stats"}) socket_.set(zmq::sockopt::subscribe, topic);
    try {
        socket_.connect(endpoint);
    } catch (const zmq::error_t& e) {
        throw std::runtime_error("cannot connect to " + endpoint + ": " + e.what());
    }
}

std::optional<StreamMessage> decodeStreamMessage(const std::string& topic, const void* payload, std::size_t size) {
    auto decode = [&](auto message) -> StreamMessage {
        if (size > static_cast<std::size_t>(INT32_MAX) || !message.ParseFromArray(payload, static_cast<int>(size)))
            throw std::runtime_error("cannot decode '" + topic + "' message");
        return message;
    };
    if (topic == "rgb") return decode(v1::RgbFrame());
    if (topic == "disparity") return decode(v1::DisparityFrame());
    if (topic == "stats") return decode(v1::PipelineStats());
    return std::nullopt;
}

std::optional<StreamMessage> FrameSubscriber::receive(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
        const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
        zmq::pollitem_t item{socket_.handle(), 0, ZMQ_POLLIN, 0};
        if (zmq::poll(&item, 1, std::max(left, std::chrono::milliseconds(0))) == 0) return std::nullopt;
        zmq::message_t topic, payload;
        if (!socket_.recv(topic, zmq::recv_flags::dontwait)) return std::nullopt;
        if (!topic.more()) throw std::runtime_error("message without payload frame (topic " + topic.to_string() + ")");
        (void)socket_.recv(payload);
        while (payload.more()) {  // tolerate extra frames from a newer schema
            zmq::message_t extra;
            (void)socket_.recv(extra);
            if (!extra.more()) break;
        }
        if (auto message = decodeStreamMessage(topic.to_string(), payload.data(), payload.size())) return message;
        // A topic this subscriber does not know (prefix matching delivers e.g. a newer daemon's
        // "rgb..." topics): skipped.
    }
}

cv::Mat colourDisparity(const cv::Mat& disparity, const cv::Mat& validity, double range) {
    cv::Mat scaled, colour;
    disparity.convertTo(scaled, CV_8U, 255.0 / (range > 0 ? range : 128.0));
    cv::applyColorMap(scaled, colour, cv::COLORMAP_TURBO);
    colour.setTo(cv::Scalar::all(0), validity == 0);
    cv::Mat dimmed = colour * 0.5;
    dimmed.copyTo(colour, validity == v1::DISPARITY_FILLED);
    return colour;
}

namespace {

std::string numbered(const std::string& dir, const char* stem, uint64_t sequence, const char* suffix = "") {
    char name[64];
    std::snprintf(name, sizeof name, "%s_%06llu%s.png", stem, static_cast<unsigned long long>(sequence), suffix);
    return (std::filesystem::path(dir) / name).string();
}

void writeImage(const std::string& path, const cv::Mat& image) {
    if (!cv::imwrite(path, image)) throw std::runtime_error("cannot write " + path);
}

void writeRgb(const std::string& dir, const v1::RgbFrame& frame) {
    cv::Mat rgb = decodeImage(frame.image()), bgr;
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
    writeImage(numbered(dir, "rgb", frame.info().sequence()), bgr);
}

void writeDisparity(const std::string& dir, const v1::DisparityFrame& frame) {
    const cv::Mat disparity = decodeImage(frame.disparity());
    const cv::Mat valid = decodeImage(frame.validity());
    if (disparity.type() != CV_32FC1 || valid.type() != CV_8UC1 || disparity.size() != valid.size())
        throw std::runtime_error("disparity message must hold 32FC1 disparity and mono8 validity of one size");
    cv::Mat kitti;
    disparity.convertTo(kitti, CV_16U, 256.0);
    kitti.setTo(0, valid != v1::DISPARITY_MEASURED);  // a KITTI map holds measurements only
    writeImage(numbered(dir, "disparity", frame.info().sequence()), kitti);

    writeImage(numbered(dir, "disparity", frame.info().sequence(), "_color"),
               colourDisparity(disparity, valid, frame.max_disparity()));
}

double percentile(std::vector<double> values, double q) {
    if (values.empty()) return 0;
    std::sort(values.begin(), values.end());
    return values[std::min(values.size() - 1, static_cast<std::size_t>(q * static_cast<double>(values.size())))];
}

}  // namespace

int runSubscriber(const SubscribeOptions& options, std::ostream& log) {
    std::error_code ec;
    if (!options.outDir.empty()) {
        std::filesystem::create_directories(options.outDir, ec);
        if (!std::filesystem::is_directory(options.outDir))
            throw std::runtime_error("cannot create output folder " + options.outDir);
    }
    FrameSubscriber subscriber(options.endpoint, options.curve);
    const auto timeout = std::chrono::milliseconds(static_cast<long>(options.timeoutS * 1000));

    std::map<uint64_t, int> halves;  // sequence -> parts received (rgb, disparity)
    long complete = 0;
    uint64_t lost = 0, reordered = 0;
    std::optional<uint64_t> lastRgb;
    std::vector<double> latenciesMs;
    const auto start = std::chrono::steady_clock::now();
    auto lastReport = start;
    long reportedComplete = 0;

    auto finish = [&](int status, const std::string& why) {
        const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        log << "received " << complete << " frames in " << seconds << " s";
        if (lost) log << ", " << lost << " lost (sequence gaps)";
        if (reordered) log << ", " << reordered << " out of order";
        if (!latenciesMs.empty())
            log << ", latency p50 " << percentile(latenciesMs, 0.5) << " ms p99 " << percentile(latenciesMs, 0.99) << " ms";
        log << "\n";
        if (!why.empty()) log << why << "\n";
        return status;
    };

    for (;;) {
        std::optional<StreamMessage> message = subscriber.receive(timeout);
        if (!message)
            return finish(1, "no message from " + options.endpoint + " for " + std::to_string(options.timeoutS) + " s");
        uint64_t sequence = 0;
        if (auto* rgb = std::get_if<v1::RgbFrame>(&*message)) {
            if (rgb->info().schema_version() != v1::SCHEMA_VERSION_1)
                return finish(1, "unsupported schema version " + std::to_string(rgb->info().schema_version()));
            sequence = rgb->info().sequence();
            if (lastRgb && sequence > *lastRgb + 1) lost += sequence - *lastRgb - 1;
            if (lastRgb && sequence <= *lastRgb) ++reordered;
            lastRgb = sequence;
            latenciesMs.push_back(static_cast<double>(rgb->info().latency_ns()) / 1e6);
            if (!options.outDir.empty()) writeRgb(options.outDir, *rgb);
        } else if (auto* disparity = std::get_if<v1::DisparityFrame>(&*message)) {
            sequence = disparity->info().sequence();
            if (!options.outDir.empty()) writeDisparity(options.outDir, *disparity);
        } else {
            const auto& stats = std::get<v1::PipelineStats>(*message);
            // A live source reports its cameras: say when one is not streaming.
            for (const auto& camera : stats.cameras())
                if (camera.state() != "streaming")
                    log << "camera " << camera.name() << " " << camera.state() << " (" << camera.frames() << " frames, "
                        << camera.unpaired() << " unpaired, lost " << camera.losses() << " times)\n";
            if (stats.end_of_stream()) {
                for (const auto& camera : stats.cameras())
                    log << "camera " << camera.name() << ": " << camera.frames() << " frames, " << camera.unpaired()
                        << " unpaired, " << camera.sensor_drops() << " dropped by the driver\n";
                if (stats.has_pair_skew())
                    log << "pair skew |p50| " << stats.pair_skew().p50_abs_us() << " us, |p99| "
                        << stats.pair_skew().p99_abs_us() << " us, drift " << stats.pair_skew().drift_us_per_s() << " us/s\n";
                if (stats.has_auto_exposure()) {
                    const auto& ae = stats.auto_exposure();
                    log << "auto exposure " << (ae.converged() ? "converged" : "adjusting") << ": level " << ae.level()
                        << " (target " << ae.target_level() << "), exposure " << ae.exposure()
                        << (ae.exposure_in_us() ? " us" : " driver units") << ", gain " << ae.gain() << "x, "
                        << ae.changes() << " changes\n";
                }
                if (!stats.error().empty()) return finish(1, "stream ended with an error: " + stats.error());
                return finish(0, "end of stream");
            }
            continue;
        }
        if (++halves[sequence] == 2) {
            halves.erase(sequence);
            ++complete;
            if (options.count > 0 && complete >= options.count) return finish(0, "");
        }
        const auto now = std::chrono::steady_clock::now();
        const double sinceReport = std::chrono::duration<double>(now - lastReport).count();
        if (sinceReport >= 1.0) {
            log << "frames " << complete << "  fps " << (complete - reportedComplete) / sinceReport << "  latency "
                << latenciesMs.back() << " ms\n";
            lastReport = now;
            reportedComplete = complete;
        }
    }
}

}  // namespace stereoisp
