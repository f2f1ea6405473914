#pragma once
// Publishes processed frames over ZeroMQ as stereoisp.v1 Protobuf messages.
// Multipart messages: topic frame ("rgb", "disparity", "stats"), then the serialised message.
//
// The socket is an XPUB so the daemon can wait for its first subscribers; sends never block:
// a slow or absent subscriber loses messages at the socket's high-water mark, never stalls
// the pipeline. Thread rules: the socket belongs to the thread that calls publish*.

#include <cstdint>
#include <optional>
#include <string>

#include <atomic>
#include <map>
#include <memory>

#include <zmq.hpp>

#include "daemon/endpoint.h"
#include "stereoisp/v1/messages.pb.h"

#include "daemon/pipeline.h"

namespace stereoisp {

// The rectified camera model published with every disparity (DisparityFrame.camera).
struct PublishedCamera {
    double fx = 0, fy = 0, cx = 0, cy = 0, baselineM = 0, doffs = 0;
    std::string frameId;
    bool nativeGeometry = true;
};

struct PublisherOptions {
    std::string endpoint = "tcp://127.0.0.1:5560";
    int sendHighWaterMark = 16;  // messages per subscriber; an RGB frame is one message
    bool rgb16 = false;          // "rgb16" instead of "rgb8"
    int lingerMs = 2000;         // how long close waits to flush queued messages
    std::string matcher, restorer, source;
    std::optional<PublishedCamera> camera;  // none for an uncalibrated (rectified) pair
    std::optional<PublishedCamera> rectifiedCamera;  // the rectified frame's, for the rectified_* topics
    bool depth = false;                     // publish "depth" (needs `camera`)
    bool depthFilled = false;               // include filled disparities in it
    std::optional<CurveServerConfig> curve;  // required for a tcp endpoint beyond loopback
};

// The "stats" message for a snapshot (also the control endpoint's status).
v1::PipelineStats statsMessage(const PipelineSnapshot& stats);

class ZmqPublisher final : public FrameSink {
public:
    // Throws std::runtime_error naming the endpoint when it cannot be bound: a bad port, an ipc
    // path a live process owns (a stale socket file is replaced).
    explicit ZmqPublisher(const PublisherOptions& options);
    ~ZmqPublisher() override;
    ZmqPublisher(const ZmqPublisher&) = delete;
    ZmqPublisher& operator=(const ZmqPublisher&) = delete;

    // Waits until `count` subscribers subscribed (to any one topic, or to everything), at
    // most timeoutMs; returns how many did.
    int waitForSubscribers(int count, int timeoutMs);

    void publish(const ProcessedFrame& frame) override;
    void publishStats(const PipelineSnapshot& stats) override;
    const std::string& endpoint() const { return bound_->endpoint(); }
    // Live change of the RGB encoding, from any thread; applies from the next frame.
    void setRgb16(bool rgb16) { rgb16_ = rgb16; }

private:
    void send(const char* topic, const google::protobuf::MessageLite& message);
    void sendRgb(const char* topic, const ProcessedFrame& frame, const cv::Mat& image);
    void sendPair(const char* rgbTopic, const char* disparityTopic, const ProcessedFrame& frame, const cv::Mat& rgb,
                  const Disparity& disparity, const std::optional<PublishedCamera>& camera);
    int drainSubscriptions();

    PublisherOptions options_;
    zmq::context_t context_;
    zmq::socket_t socket_;
    std::unique_ptr<BoundEndpoint> bound_;
    std::atomic<bool> rgb16_;
    std::map<std::string, int> subscriptions_;  // topic -> subscriptions seen (for waitForSubscribers)
};

}  // namespace stereoisp
