#pragma once
// Client side of the stereoispd stream: a ZeroMQ SUB socket that yields decoded messages,
// and the `stereoisp sub` job that writes what arrives to a folder.

#include <chrono>
#include <iosfwd>
#include <optional>
#include <string>
#include <variant>

#include <opencv2/core.hpp>
#include <zmq.hpp>

#include "common/curve_keys.h"
#include "stereoisp/v1/messages.pb.h"

namespace stereoisp {

struct CurveClientKeys {
    std::string serverPublicKey;  // Z85; empty = no CURVE
    CurveKeyPair client;
};

using StreamMessage = std::variant<v1::RgbFrame, v1::DisparityFrame, v1::PipelineStats>;

// One message as it came off the wire: nullopt for a topic this subscriber does not know;
// throws std::runtime_error for a payload that cannot be decoded.
std::optional<StreamMessage> decodeStreamMessage(const std::string& topic, const void* payload, std::size_t size);

// Owns its context and socket. Thread rules: one thread uses a subscriber.
class FrameSubscriber {
public:
    // Connects and subscribes to rgb, disparity and stats; throws std::runtime_error naming
    // the endpoint when it is malformed. With `curve.serverPublicKey`, the connection is
    // encrypted and authenticated (a daemon with --curve-secret lets in only listed clients).
    explicit FrameSubscriber(const std::string& endpoint, const CurveClientKeys& curve = {});
    // Next message, or nullopt when none arrived within `timeout`; topics it does not know
    // are skipped. Throws std::runtime_error for a message that cannot be decoded.
    std::optional<StreamMessage> receive(std::chrono::milliseconds timeout);

private:
    zmq::context_t context_;
    zmq::socket_t socket_;
};

// The BGR preview of a disparity map: TURBO over 0..range, filled pixels at half brightness,
// none black (`sub`'s disparity_N_color.png, the viewer's disparity view).
cv::Mat colourDisparity(const cv::Mat& disparity, const cv::Mat& validity, double range);

struct SubscribeOptions {
    std::string endpoint;
    std::string outDir;      // "" = write nothing (watch fps and latency only)
    CurveClientKeys curve;
    long count = 0;          // stop after this many complete RGB + disparity pairs; 0 = until end
    double timeoutS = 10;    // give up after this long without a message
};

// Writes rgb_NNNNNN.png, disparity_NNNNNN.png (16-bit, value = d * 256, 0 = invalid, the
// KITTI convention; measured pixels only) and disparity_NNNNNN_color.png (filled holes at
// half brightness); prints fps and latency to `log`.
// Returns the exit status: 0 done, 1 the stream ended with an error or went silent.
int runSubscriber(const SubscribeOptions& options, std::ostream& log);

}  // namespace stereoisp
