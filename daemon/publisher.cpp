#include "daemon/publisher.h"

#include <chrono>
#include <cstring>
#include <string_view>

#include <limits>
#include <stdexcept>

#include <opencv2/core.hpp>

#include "isp/rgb8.h"
#include "proto/image_message.h"
#include "stereoisp/v1/messages.pb.h"

namespace stereoisp {

namespace {

// The topics this publisher sends; a subscription is accepted only when it is a prefix of one
// (or empty: everything), so no client can make the socket keep arbitrary topics.
constexpr const char* kTopics[] = {"rgb", "disparity", "stats", "depth", "rectified_rgb", "rectified_disparity", "single_rgb"};
constexpr int kMaxInboundBytes = 256;  // a subscription message: 1 byte + a topic
constexpr int kMaxCurveInboundBytes = 1024;

bool acceptedTopic(const std::string& topic) {
    for (const char* known : kTopics)
        if (std::string_view(known).substr(0, topic.size()) == topic) return true;
    return false;
}

}  // namespace

ZmqPublisher::ZmqPublisher(const PublisherOptions& options)
    : options_(options), context_(1), socket_(context_, zmq::socket_type::xpub), rgb16_(options.rgb16) {
    socket_.set(zmq::sockopt::sndhwm, options.sendHighWaterMark);
    socket_.set(zmq::sockopt::linger, options.lingerMs);
    // A peer sending more is disconnected. The limit holds for handshake commands too, and a
    // CURVE INITIATE is about 300 bytes.
    socket_.set(zmq::sockopt::maxmsgsize, int64_t{options.curve ? kMaxCurveInboundBytes : kMaxInboundBytes});
    socket_.set(zmq::sockopt::xpub_manual, 1);                 // subscriptions pass acceptedTopic first
    bound_ = std::make_unique<BoundEndpoint>(context_, socket_, options.endpoint, "publish", options.curve);
}

ZmqPublisher::~ZmqPublisher() {
    socket_.close();
    bound_.reset();  // removes an ipc socket file: no stale socket left behind
}

int ZmqPublisher::drainSubscriptions() {
    zmq::message_t message;
    while (socket_.recv(message, zmq::recv_flags::dontwait)) {
        const auto* bytes = static_cast<const char*>(message.data());
        if (message.size() < 1 || (bytes[0] != 0 && bytes[0] != 1)) continue;
        const std::string topic(bytes + 1, message.size() - 1);
        if (!acceptedTopic(topic)) continue;  // nothing is kept for a topic that is never sent
        // In manual mode the subscription applies to the peer whose message was just read.
        if (bytes[0] == 1) socket_.set(zmq::sockopt::subscribe, topic);
        else socket_.set(zmq::sockopt::unsubscribe, topic);
        if (bytes[0] == 1) ++subscriptions_[topic];
        else if (subscriptions_[topic] > 0) --subscriptions_[topic];
    }
    // A subscriber takes one or more topics: the most-subscribed topic (with those taking
    // everything) counts the subscribers, so a stats-only watcher counts as well as a viewer.
    int most = 0;
    for (const auto& [topic, count] : subscriptions_)
        if (!topic.empty()) most = std::max(most, count);
    return most + (subscriptions_.count("") ? subscriptions_.at("") : 0);
}

int ZmqPublisher::waitForSubscribers(int count, int timeoutMs) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeoutMs);
    int joined = 0;
    while (joined < count) {
        const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
        if (left.count() <= 0) break;
        zmq::pollitem_t item{socket_.handle(), 0, ZMQ_POLLIN, 0};
        zmq::poll(&item, 1, left);
        joined = drainSubscriptions();
    }
    return joined;
}

void ZmqPublisher::send(const char* topic, const google::protobuf::MessageLite& message) {
    drainSubscriptions();  // subscription notices would otherwise pile up unread
    // Serialised straight into the ZeroMQ message: one copy of the image bytes, not three
    // (a string, then the message) - a few milliseconds per 1280x720 frame.
    zmq::message_t payload(message.ByteSizeLong());
    if (!message.SerializeToArray(payload.data(), static_cast<int>(payload.size())))
        throw std::runtime_error(std::string("cannot serialise the ") + topic + " message");
    socket_.send(zmq::buffer(std::string(topic)), zmq::send_flags::sndmore | zmq::send_flags::dontwait);
    socket_.send(payload, zmq::send_flags::dontwait);
}

namespace {

void fillInfo(const ProcessedFrame& frame, const PublisherOptions& options, v1::FrameInfo& info) {
    info.set_schema_version(v1::SCHEMA_VERSION_1);
    info.set_sequence(frame.sequence);
    info.mutable_primary_capture()->set_monotonic_ns(frame.primaryCapture.monotonicNs);
    info.mutable_primary_capture()->set_wall_ns(frame.primaryCapture.wallNs);
    info.mutable_secondary_capture()->set_monotonic_ns(frame.secondaryCapture.monotonicNs);
    info.mutable_secondary_capture()->set_wall_ns(frame.secondaryCapture.wallNs);
    info.set_pair_skew_ns(frame.secondaryCapture.monotonicNs - frame.primaryCapture.monotonicNs);
    info.set_latency_ns(monotonicNowNs() - frame.acquiredNs);
    info.mutable_noise()->set_a(frame.noise.a);
    info.mutable_noise()->set_b(frame.noise.b);
    if (frame.secondaryNoise) {
        info.mutable_secondary_noise()->set_a(frame.secondaryNoise->a);
        info.mutable_secondary_noise()->set_b(frame.secondaryNoise->b);
    }
    info.set_matcher(frame.matcher.empty() ? options.matcher : frame.matcher);
    info.set_restorer(frame.restorer.empty() ? options.restorer : frame.restorer);
    info.set_source(options.source);
    auto meta = [](uint64_t sequence, const FrameControls& controls, v1::FrameMeta& out) {
        out.set_sensor_sequence(sequence);
        out.set_exposure_us(controls.exposureUs);
        out.set_analogue_gain(controls.analogueGain);
    };
    meta(frame.primarySensorSequence, frame.primaryControls, *info.mutable_primary_meta());
    meta(frame.secondarySensorSequence, frame.secondaryControls, *info.mutable_secondary_meta());
    if (frame.colour) {
        v1::ColourInfo* colour = info.mutable_colour();
        colour->set_domain("linear");
        for (double g : frame.colour->whiteBalance) colour->add_white_balance(g);
        for (double v : frame.colour->cameraToSrgb.val) colour->add_camera_to_srgb(v);
        colour->set_estimated(frame.colour->estimated);
        colour->set_lens_shading(frame.colour->lensShading);
        colour->set_secondary_lens_shading(frame.colour->secondaryLensShading);
        colour->set_colour_temperature_k(frame.colour->colourTemperature);
        colour->set_transfer(frame.colour->linearOutput ? "linear" : "srgb");
    }
}

void setCamera(const PublishedCamera& camera, v1::RectifiedCameraModel& model) {
    model.set_fx(camera.fx);
    model.set_fy(camera.fy);
    model.set_cx(camera.cx);
    model.set_cy(camera.cy);
    model.set_baseline_m(camera.baselineM);
    model.set_doffs(camera.doffs);
    model.set_frame_id(camera.frameId);
    model.set_native_geometry(camera.nativeGeometry);
}

// REP 117: NaN without a measurement, +Inf beyond the far limit.
cv::Mat depthOf(const Disparity& disparity, const PublishedCamera& camera, bool filled) {
    const cv::Mat use = filled ? disparity.valid : disparity.measuredMask();
    cv::Mat depth(disparity.values.size(), CV_32FC1);
    const double fb = camera.fx * camera.baselineM;
    for (int y = 0; y < depth.rows; ++y) {
        const float* d = disparity.values.ptr<float>(y);
        const uint8_t* ok = use.ptr<uint8_t>(y);
        float* out = depth.ptr<float>(y);
        for (int x = 0; x < depth.cols; ++x) {
            const double shifted = d[x] + camera.doffs;
            out[x] = !ok[x] ? std::numeric_limits<float>::quiet_NaN()
                     : shifted <= 0 ? std::numeric_limits<float>::infinity()
                                    : static_cast<float>(fb / shifted);
        }
    }
    return depth;
}

}  // namespace

void ZmqPublisher::sendRgb(const char* topic, const ProcessedFrame& frame, const cv::Mat& image) {
    v1::RgbFrame rgb;
    fillInfo(frame, options_, *rgb.mutable_info());
    if (rgb16_) {
        cv::Mat rgb16;
        image.convertTo(rgb16, CV_16UC3, 65535.0);
        encodeImage(rgb16, *rgb.mutable_image());
    } else {
        encodeImage(toRgb8(image), *rgb.mutable_image());
    }
    send(topic, rgb);
}

void ZmqPublisher::sendPair(const char* rgbTopic, const char* disparityTopic, const ProcessedFrame& frame,
                            const cv::Mat& image, const Disparity& values, const std::optional<PublishedCamera>& camera) {
    sendRgb(rgbTopic, frame, image);

    v1::DisparityFrame disparity;
    fillInfo(frame, options_, *disparity.mutable_info());
    encodeImage(values.values, *disparity.mutable_disparity());
    static_assert(kValidityMeasured == v1::DISPARITY_MEASURED && kValidityFilled == v1::DISPARITY_FILLED);
    encodeImage(values.validityCode(), *disparity.mutable_validity());
    disparity.set_max_disparity(frame.maxDisparity);
    if (camera) setCamera(*camera, *disparity.mutable_camera());
    send(disparityTopic, disparity);
}

void ZmqPublisher::publish(const ProcessedFrame& frame) {
    sendPair("rgb", "disparity", frame, frame.rgb, frame.disparity, options_.camera);
    if (options_.depth && options_.camera) {
        v1::DepthFrame depth;
        fillInfo(frame, options_, *depth.mutable_info());
        encodeImage(depthOf(frame.disparity, *options_.camera, options_.depthFilled), *depth.mutable_depth());
        setCamera(*options_.camera, *depth.mutable_camera());
        send("depth", depth);
    }
    if (!frame.rgbSingle.empty()) sendRgb("single_rgb", frame, frame.rgbSingle);
    if (!frame.rgbRectified.empty())
        sendPair("rectified_rgb", "rectified_disparity", frame, frame.rgbRectified, frame.disparityRectified,
                 options_.rectifiedCamera);
}

v1::PipelineStats statsMessage(const PipelineSnapshot& stats) {
    v1::PipelineStats message;
    message.set_schema_version(v1::SCHEMA_VERSION_1);
    message.set_pairs_acquired(stats.acquired);
    message.set_pairs_published(stats.published);
    message.set_pairs_dropped(stats.dropped);
    message.set_pairs_failed(stats.failed);
    message.set_defects_corrected(stats.defectsCorrected);
    message.set_fps(stats.fps);
    message.set_latency_p50_ms(stats.latency.p50Ms);
    message.set_latency_p99_ms(stats.latency.p99Ms);
    for (const auto& stage : stats.stages) {
        v1::StageTiming* timing = message.add_stages();
        timing->set_stage(stage.stage);
        timing->set_frames(stage.timing.count);
        timing->set_mean_ms(stage.timing.meanMs);
        timing->set_p50_ms(stage.timing.p50Ms);
        timing->set_p99_ms(stage.timing.p99Ms);
    }
    message.set_end_of_stream(stats.endOfStream);
    message.set_error(stats.error);
    message.set_threads(stats.threads);
    for (const auto& camera : stats.source.cameras) {
        v1::CameraStats* out = message.add_cameras();
        out->set_name(camera.name);
        out->set_state(cameraStateName(camera.state));
        out->set_frames(camera.frames);
        out->set_unpaired(camera.unpaired);
        out->set_sensor_drops(camera.sensorDrops);
        out->set_corrupt(camera.corrupt);
        out->set_losses(camera.losses);
        out->set_reopens(camera.reopens);
        out->set_stalls(camera.stalls);
        out->set_exposure_us(camera.exposureUs);
        out->set_analogue_gain(camera.analogueGain);
    }
    if (const ExposureStats& exposure = stats.source.exposure; exposure.automatic) {
        v1::AutoExposure* out = message.mutable_auto_exposure();
        out->set_converged(exposure.converged);
        out->set_level(exposure.level);
        out->set_target_level(exposure.targetLevel);
        out->set_exposure(exposure.exposure);
        out->set_exposure_in_us(exposure.microseconds);
        out->set_gain(exposure.gain);
        out->set_changes(exposure.changes);
    }
    if (!stats.source.cameras.empty()) {
        const SkewStats& skew = stats.source.skew;
        v1::PairSkew* out = message.mutable_pair_skew();
        out->set_pairs(skew.pairs);
        out->set_p50_abs_us(skew.p50AbsUs);
        out->set_p99_abs_us(skew.p99AbsUs);
        out->set_mean_us(skew.meanUs);
        out->set_drift_us_per_s(skew.driftUsPerS);
        out->set_tolerance_us(skew.toleranceUs);
    }
    return message;
}

void ZmqPublisher::publishStats(const PipelineSnapshot& stats) { send("stats", statsMessage(stats)); }

}  // namespace stereoisp
