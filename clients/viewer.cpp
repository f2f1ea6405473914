#include "clients/viewer.h"

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <deque>
#include <mutex>
#include <optional>
#include <ostream>
#include <sstream>
#include <thread>

#include <httplib.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "clients/viewer_page.h"
#include "common/signal_watcher.h"
#include "proto/image_message.h"

namespace stereoisp {

std::string cameraSummary(const v1::ColourInfo* colour, const v1::AutoExposure* exposure) {
    std::ostringstream text;
    text.setf(std::ios::fixed);
    if (exposure) {
        text.precision(0);
        text << "exposure " << exposure->exposure() << (exposure->exposure_in_us() ? " us" : " (driver units)");
        text.precision(2);
        text << " x " << exposure->gain() << " gain, level ";
        text.precision(3);
        text << exposure->level() << " / " << exposure->target_level()
             << (exposure->converged() ? " (converged)" : " (adjusting)");
    }
    if (colour && colour->domain() == "linear" && colour->white_balance_size() == 3) {
        if (exposure) text << " | ";
        if (colour->colour_temperature_k() > 0) {
            text.precision(0);
            text << colour->colour_temperature_k() << " K, ";
        }
        text.precision(2);
        text << "white balance " << colour->white_balance(0) << " " << colour->white_balance(1) << " "
             << colour->white_balance(2) << (colour->estimated() ? " (estimated)" : " (given)")
             << (colour->lens_shading() ? (colour->secondary_lens_shading() ? ", lens shading corrected (both lenses)"
                                                                              : ", lens shading corrected")
                                        : "")
             << (colour->transfer() == "linear" ? ", linear RGB (shown as is: dark)" : "");
    }
    return text.str();
}

std::string noiseSummary(const v1::FrameInfo& info) {
    auto model = [](const v1::NoiseParams& noise) {
        char text[64];
        std::snprintf(text, sizeof text, "%.3g x + %.3g", noise.a(), noise.b());
        return std::string(text);
    };
    if (!info.has_noise() || (info.noise().a() <= 0 && info.noise().b() <= 0)) return "";
    std::string text = "noise " + model(info.noise());
    if (info.has_secondary_noise()) text += ", the secondary's " + model(info.secondary_noise()) + " (views weighed by it)";
    return text;
}

namespace {

using Clock = std::chrono::steady_clock;

struct StatsPoint {
    double t = 0, fps = 0, p50 = 0, p99 = 0, skew = 0, drops = 0;
};

// What the page shows, as the receiver last saw it.
class ViewerState {
public:
    void setRgb(const v1::RgbFrame& frame, bool single) {
        cv::Mat rgb = decodeImage(frame.image()), bgr;
        if (rgb.depth() == CV_16U) rgb.convertTo(rgb, CV_8U, 1.0 / 257);
        cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
        std::vector<uchar> encoded;
        // PNG (fast compression): exactly what was published. JPEG at q95 cost 8 dB here, its 4:2:0
        // chroma on the restored detail (OpenCV 4.6 cannot write 4:4:4).
        cv::imencode(".png", bgr, encoded, {cv::IMWRITE_PNG_COMPRESSION, 1});
        std::lock_guard lock(mutex_);
        touch();
        keep(single ? single_ : rgb_, frame.info().sequence(), std::move(encoded));
        if (single) singleSeen_ = Clock::now();
        if (!single) {
            sequence_ = frame.info().sequence();
            size_ = rgb.size();
            matcher_ = frame.info().matcher();
            restorer_ = frame.info().restorer();
            colour_ = frame.info().has_colour() ? std::optional(frame.info().colour()) : std::nullopt;
            noise_ = noiseSummary(frame.info());
            ++frames_;
        }
    }
    void setDisparity(const v1::DisparityFrame& frame, int quality) {
        cv::Mat values = decodeImage(frame.disparity()), validity = decodeImage(frame.validity());
        if (values.type() != CV_32FC1 || validity.type() != CV_8UC1 || values.size() != validity.size())
            throw std::runtime_error("disparity message must hold 32FC1 disparity and mono8 validity of one size");
        std::vector<uchar> encoded;
        cv::imencode(".jpg", colourDisparity(values, validity, frame.max_disparity()), encoded,
                     {cv::IMWRITE_JPEG_QUALITY, quality});  // a smooth colour map: JPEG is plenty
        std::lock_guard lock(mutex_);
        touch();
        keep(disparityJpeg_, frame.info().sequence(), std::move(encoded));
        disparity_ = values;
        validity_ = validity;
        hasCamera_ = frame.has_camera() && frame.camera().fx() > 0;
        if (hasCamera_) camera_ = frame.camera();
    }
    void addStats(const v1::PipelineStats& stats) {
        std::lock_guard lock(mutex_);
        touch();
        StatsPoint point;
        point.t = std::chrono::duration<double>(Clock::now() - started_).count();
        point.fps = stats.fps();
        point.p50 = stats.latency_p50_ms();
        point.p99 = stats.latency_p99_ms();
        point.skew = stats.has_pair_skew() ? stats.pair_skew().p99_abs_us() : 0;
        point.drops = static_cast<double>(stats.pairs_dropped() + stats.pairs_failed());
        exposure_ = stats.has_auto_exposure() ? std::optional(stats.auto_exposure()) : std::nullopt;
        history_.push_back(point);
        if (history_.size() > kHistory) history_.pop_front();
    }

    std::string stateJson(const std::string& endpoint, double staleS) const {
        std::lock_guard lock(mutex_);
        const auto now = Clock::now();
        const bool streaming = seen_ && now - lastMessage_ < std::chrono::duration<double>(staleS);
        const bool single = !single_.empty() && now - singleSeen_ < std::chrono::duration<double>(staleS);
        std::ostringstream json;
        json << "{\"streaming\":" << (streaming ? "true" : "false") << ",\"seq\":" << sequence_ << ",\"frames\":" << frames_
             << ",\"width\":" << size_.width << ",\"height\":" << size_.height << ",\"single\":" << (single ? "true" : "false")
             << ",\"depth\":" << (hasCamera_ ? "true" : "false") << ",\"endpoint\":\"" << escaped(endpoint)
             << "\",\"matcher\":\"" << escaped(matcher_) << "\",\"restorer\":\"" << escaped(restorer_)
             << "\",\"camera\":\"" << escaped(cameraLine())
             << "\",\"stats\":[";
        for (std::size_t i = 0; i < history_.size(); ++i) {
            const StatsPoint& p = history_[i];
            json << (i ? "," : "") << "{\"t\":" << p.t << ",\"fps\":" << p.fps << ",\"p50\":" << p.p50 << ",\"p99\":" << p.p99
                 << ",\"skew\":" << p.skew << ",\"drops\":" << p.drops << "}";
        }
        json << "]}";
        return json.str();
    }
    // Disparity, its kind and (with a calibrated rig) depth at one pixel.
    std::string atJson(int x, int y) const {
        std::lock_guard lock(mutex_);
        if (disparity_.empty() || x < 0 || y < 0 || x >= disparity_.cols || y >= disparity_.rows) return "{}";
        const float d = disparity_.at<float>(y, x);
        const uint8_t v = validity_.at<uint8_t>(y, x);
        std::ostringstream json;
        json << "{\"valid\":" << (v ? "true" : "false") << ",\"disparity\":" << d << ",\"kind\":\""
             << (v == v1::DISPARITY_MEASURED ? "measured" : v == v1::DISPARITY_FILLED ? "filled" : "none") << "\"";
        if (hasCamera_ && v && d + camera_.doffs() > 0)
            json << ",\"depth_m\":" << camera_.fx() * camera_.baseline_m() / (d + camera_.doffs());
        json << "}";
        return json.str();
    }
    // The image of pair `sequence` while it is among the last few kept, else the latest.
    bool image(const std::string& which, std::optional<uint64_t> sequence, std::string& out) const {
        std::lock_guard lock(mutex_);
        const Recent& images = which == "rgb" ? rgb_ : which == "single" ? single_ : disparityJpeg_;
        if (images.empty()) return false;
        const auto* chosen = &images.back();
        for (const auto& image : images)
            if (sequence && image.first == *sequence) chosen = &image;
        out.assign(chosen->second.begin(), chosen->second.end());
        return true;
    }

private:
    // Called with mutex_ held.
    std::string cameraLine() const {
        const std::string camera = cameraSummary(colour_ ? &*colour_ : nullptr, exposure_ ? &*exposure_ : nullptr);
        return camera.empty() || noise_.empty() ? camera + noise_ : camera + " | " + noise_;
    }
    static constexpr std::size_t kHistory = 300;
    static constexpr std::size_t kRecentImages = 8;  // a page asking for pair N gets pair N, not a later one
    using Recent = std::deque<std::pair<uint64_t, std::vector<uchar>>>;
    static void keep(Recent& images, uint64_t sequence, std::vector<uchar> encoded) {
        images.emplace_back(sequence, std::move(encoded));
        if (images.size() > kRecentImages) images.pop_front();
    }
    static std::string escaped(const std::string& text) {
        std::string out;
        for (char c : text) {
            if (c == '"' || c == '\\') out += '\\';
            if (static_cast<unsigned char>(c) >= 0x20) out += c;
        }
        return out;
    }
    void touch() {
        seen_ = true;
        lastMessage_ = Clock::now();
    }

    mutable std::mutex mutex_;
    const Clock::time_point started_ = Clock::now();
    Clock::time_point lastMessage_, singleSeen_;
    bool seen_ = false;
    Recent rgb_, single_, disparityJpeg_;
    cv::Mat disparity_, validity_;
    bool hasCamera_ = false;
    v1::RectifiedCameraModel camera_;
    uint64_t sequence_ = 0, frames_ = 0;
    cv::Size size_;
    std::string matcher_, restorer_;
    std::optional<v1::ColourInfo> colour_;       // the last frame's
    std::string noise_;                          // the last frame's noiseSummary
    std::optional<v1::AutoExposure> exposure_;   // the last stats'
    std::deque<StatsPoint> history_;
};

void receive(const ViewerOptions& options, ViewerState& state, const std::atomic<bool>& stop, std::ostream& log) {
    zmq::context_t context(1);
    zmq::socket_t socket(context, zmq::socket_type::sub);
    socket.set(zmq::sockopt::rcvhwm, 8);  // a slow viewer drops frames, the daemon never waits
    socket.set(zmq::sockopt::reconnect_ivl, 200);
    if (!options.curve.serverPublicKey.empty()) applyCurveClient(socket, options.curve.serverPublicKey, options.curve.client);
    for (const char* topic : {"rgb", "disparity", "stats", "single_rgb"}) socket.set(zmq::sockopt::subscribe, topic);
    socket.connect(options.endpoint);
    uint64_t bad = 0;
    while (!stop) {
        zmq::pollitem_t item{socket.handle(), 0, ZMQ_POLLIN, 0};
        zmq::poll(&item, 1, std::chrono::milliseconds(100));
        if (!(item.revents & ZMQ_POLLIN)) continue;
        zmq::message_t topicPart, payload;
        if (!socket.recv(topicPart, zmq::recv_flags::dontwait)) continue;
        if (!topicPart.more() || !socket.recv(payload, zmq::recv_flags::dontwait)) continue;
        const std::string topic = topicPart.to_string();
        try {
            const int size = static_cast<int>(payload.size());
            if (topic == "rgb" || topic == "single_rgb") {
                v1::RgbFrame frame;
                if (!frame.ParseFromArray(payload.data(), size)) throw std::runtime_error("cannot decode '" + topic + "'");
                state.setRgb(frame, topic == "single_rgb");
            } else if (topic == "disparity") {
                v1::DisparityFrame frame;
                if (!frame.ParseFromArray(payload.data(), size)) throw std::runtime_error("cannot decode 'disparity'");
                state.setDisparity(frame, options.jpegQuality);
            } else if (topic == "stats") {
                v1::PipelineStats stats;
                if (!stats.ParseFromArray(payload.data(), size)) throw std::runtime_error("cannot decode 'stats'");
                state.addStats(stats);
            }
        } catch (const std::exception& e) {
            if (++bad <= 5) log << "view: skipped a message: " << e.what() << std::endl;
        }
    }
}

}  // namespace

int runViewer(const ViewerOptions& options, std::ostream& log) {
    const auto colon = options.http.rfind(':');
    const std::string host = colon == std::string::npos ? options.http : options.http.substr(0, colon);
    const std::string portText = colon == std::string::npos ? "" : options.http.substr(colon + 1);
    if (portText.empty() || portText.size() > 5 || portText.find_first_not_of("0123456789") != std::string::npos ||
        std::stoi(portText) > 65535)
        throw std::invalid_argument("--http must be HOST:PORT with a port from 0 to 65535, got '" + options.http + "'");
    httplib::Server server;
    ViewerState state;
    server.Get("/", [](const httplib::Request&, httplib::Response& response) {
        response.set_content(kViewerPage, "text/html; charset=utf-8");
    });
    server.Get("/api/state", [&](const httplib::Request&, httplib::Response& response) {
        response.set_header("Cache-Control", "no-store");
        response.set_content(state.stateJson(options.endpoint, options.staleS), "application/json");
    });
    server.Get("/api/at", [&](const httplib::Request& request, httplib::Response& response) {
        const auto number = [&](const char* name) {
            const std::string text = request.get_param_value(name);
            return text.empty() || text.size() > 6 || text.find_first_not_of("0123456789") != std::string::npos
                       ? -1
                       : std::stoi(text);
        };
        response.set_content(state.atJson(number("x"), number("y")), "application/json");
    });
    for (const std::string which : {"rgb", "disparity", "single"})
        server.Get("/image/" + which, [&state, which](const httplib::Request& request, httplib::Response& response) {
            const std::string seq = request.get_param_value("seq");
            std::optional<uint64_t> sequence;
            if (!seq.empty() && seq.size() < 20 && seq.find_first_not_of("0123456789") == std::string::npos)
                sequence = std::stoull(seq);
            std::string encoded;
            if (!state.image(which, sequence, encoded)) {
                response.status = 404;
                return;
            }
            response.set_header("Cache-Control", "no-store");
            response.set_content(std::move(encoded), which == "disparity" ? "image/jpeg" : "image/png");
        });

    const int port = std::stoi(portText) == 0 ? server.bind_to_any_port(host) : server.bind_to_port(host, std::stoi(portText)) ? std::stoi(portText) : -1;
    if (port <= 0) {
        log << "view: cannot serve on " << options.http << " (address in use or not this machine's)" << std::endl;
        return 2;
    }
    std::atomic<bool> stop{false};
    SignalWatcher signals([&](int) {
        stop = true;
        server.stop();
    });
    std::thread receiver([&] { receive(options, state, stop, log); });
    log << "view: http://" << host << ":" << port << "/ showing " << options.endpoint << std::endl;
    server.listen_after_bind();
    stop = true;
    receiver.join();
    return 0;
}

}  // namespace stereoisp
