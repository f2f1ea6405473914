#include "capture/libcamera_camera.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <map>
#include <mutex>
#include <optional>

#include <sys/mman.h>

#include <libcamera/camera.h>
#include <libcamera/camera_manager.h>
#include <libcamera/control_ids.h>
#include <libcamera/framebuffer_allocator.h>
#include <libcamera/property_ids.h>
#include <libcamera/request.h>
#include <libcamera/stream.h>

#include <spdlog/spdlog.h>

#include "capture/libcamera_formats.h"
#include "common/clock.h"
#include "isp/mosaic.h"

namespace stereoisp {

struct LibcameraCameras::Impl {
    std::unique_ptr<libcamera::CameraManager> manager;
};

namespace {

class LibcameraStream final : public CameraStream {
public:
    LibcameraStream(std::shared_ptr<LibcameraCameras> owner, std::shared_ptr<libcamera::Camera> camera,
                    const CameraRequest& request)
        : owner_(std::move(owner)), camera_(std::move(camera)), request_(request), name_(camera_->id()) {
        if (camera_->acquire() != 0) throw CaptureError("libcamera camera '" + name_ + "': in use by another process");
        acquired_ = true;
        try {
            configure();
            allocate();
            start();
        } catch (...) {
            release();
            throw;
        }
    }
    ~LibcameraStream() override { release(); }

    std::optional<RawFrame> next(int timeoutMs) override {
        std::unique_lock lock(mutex_);
        wake_.wait_for(lock, std::chrono::milliseconds(timeoutMs),
                       [this] { return !frames_.empty() || disconnected_ || !failure_.empty(); });
        if (disconnected_) throw DeviceLost("libcamera camera '" + name_ + "': disconnected");
        if (!failure_.empty()) {
            const std::string why = std::move(failure_);
            failure_.clear();
            throw CorruptFrame(why);
        }
        if (frames_.empty()) return std::nullopt;
        RawFrame frame = std::move(frames_.front());
        frames_.pop_front();
        return frame;
    }
    std::string name() const override { return name_; }
    double fps() const override { return request_.fps; }

    std::optional<ExposureRange> exposureRange() const override { return exposureRange_; }
    std::optional<SensorArea> sensorArea() const override { return sensorArea_; }
    ExposureSettings exposureSettings() const override {
        std::lock_guard lock(mutex_);
        return settings_;
    }
    // Handed to libcamera's thread, which sets it on the next request it queues.
    ExposureSettings setExposure(const ExposureSettings& wanted) override {
        if (!exposureRange_) return exposureSettings();
        std::lock_guard lock(mutex_);
        settings_.exposure = std::clamp(std::round(wanted.exposure), exposureRange_->minExposure, exposureRange_->maxExposure);
        settings_.gain = std::clamp(wanted.gain, exposureRange_->minGain, exposureRange_->maxGain);
        pendingExposure_ = true;
        return settings_;
    }

private:
    void configure() {
        const libcamera::PixelFormat pixel = libcameraFormatFor(request_.format);
        if (!pixel.isValid()) throw CaptureError("libcamera has no pixel format for " + request_.format.toString());
        config_ = camera_->generateConfiguration({libcamera::StreamRole::Raw});
        if (!config_ || config_->size() != 1)
            throw CaptureError("libcamera camera '" + name_ + "': offers no raw stream");
        libcamera::StreamConfiguration& stream = config_->at(0);
        stream.pixelFormat = pixel;
        stream.size = {request_.width, request_.height};
        stream.bufferCount = request_.buffers;
        const auto status = config_->validate();
        if (status == libcamera::CameraConfiguration::Invalid)
            throw CaptureError("libcamera camera '" + name_ + "': raw " + request_.format.toString() + " " +
                               std::to_string(request_.width) + "x" + std::to_string(request_.height) + " is invalid");
        if (stream.pixelFormat != pixel || stream.size.width != request_.width || stream.size.height != request_.height) {
            const auto offered = bayerFormatForLibcamera(stream.pixelFormat);
            throw CaptureError("libcamera camera '" + name_ + "': refused " + request_.format.toString() + " " +
                               std::to_string(request_.width) + "x" + std::to_string(request_.height) + ", offered " +
                               (offered ? offered->toString() : stream.pixelFormat.toString()) + " " +
                               stream.size.toString());
        }
        if (camera_->configure(config_.get()) != 0)
            throw CaptureError("libcamera camera '" + name_ + "': configure failed");
        stream_ = stream.stream();
        stride_ = stream.stride;
        readSensorArea();
    }

    // ScalerCropMaximum is the configured mode's crop within the active area (valid once
    // configured; the Raspberry Pi pipeline sets it to the sensor's analogue crop).
    void readSensorArea() {
        const libcamera::ControlList& properties = camera_->properties();
        const auto crop = properties.get(libcamera::properties::ScalerCropMaximum);
        const auto active = properties.get(libcamera::properties::PixelArrayActiveAreas);
        if (!crop || !active || active->empty()) {
            spdlog::info("libcamera camera '{}': reports no crop on its sensor; its frames are taken as the whole array", name_);
            return;
        }
        const libcamera::Rectangle& array = (*active)[0];
        sensorArea_ = SensorArea{{static_cast<int>(array.width), static_cast<int>(array.height)},
                                 {crop->x, crop->y, static_cast<int>(crop->width), static_cast<int>(crop->height)}};
    }

    void allocate() {
        allocator_ = std::make_unique<libcamera::FrameBufferAllocator>(camera_);
        if (allocator_->allocate(stream_) < 0) throw CaptureError("libcamera camera '" + name_ + "': cannot allocate buffers");
        for (const auto& buffer : allocator_->buffers(stream_)) {
            const auto& plane = buffer->planes().at(0);
            const int fd = plane.fd.get();
            // Map each dma-buf once, whole, and address planes inside it.
            if (!maps_.count(fd)) {
                const std::size_t length = plane.offset + plane.length;
                void* address = ::mmap(nullptr, length, PROT_READ, MAP_SHARED, fd, 0);
                if (address == MAP_FAILED)
                    throw CaptureError("libcamera camera '" + name_ + "': mmap failed (" + std::strerror(errno) + ")");
                maps_[fd] = {address, length};
            }
            std::unique_ptr<libcamera::Request> request = camera_->createRequest();
            if (!request || request->addBuffer(stream_, buffer.get()) != 0)
                throw CaptureError("libcamera camera '" + name_ + "': cannot create a request");
            requests_.push_back(std::move(request));
        }
    }

    // The rig's loop drives ExposureTime and AnalogueGain where the camera has both.
    void findExposureRange() {
        const libcamera::ControlInfoMap& info = camera_->controls();
        const auto time = info.find(&libcamera::controls::ExposureTime);
        const auto gain = info.find(&libcamera::controls::AnalogueGain);
        if (time == info.end() || gain == info.end()) {
            spdlog::warn("libcamera camera '{}': has no ExposureTime and AnalogueGain controls; the rig's auto "
                         "exposure cannot drive it", name_);
            return;
        }
        ExposureRange range;
        range.minExposure = std::max(1, time->second.min().get<int32_t>());
        range.maxExposure = time->second.max().get<int32_t>();
        range.minGain = std::max(1.0f, gain->second.min().get<float>());
        range.maxGain = gain->second.max().get<float>();
        range.microseconds = true;
        if (request_.fps > 0) range.maxExposure = std::min(range.maxExposure, std::floor(1e6 / request_.fps));
        if (!(range.maxExposure >= range.minExposure && range.maxGain >= range.minGain)) {
            spdlog::warn("libcamera camera '{}': reports empty exposure or gain ranges; the rig's auto exposure cannot "
                         "drive it", name_);
            return;
        }
        exposureRange_ = range;
        settings_.exposure = std::clamp(request_.exposureUs > 0 ? request_.exposureUs : 10000.0, range.minExposure,
                                        range.maxExposure);
        settings_.gain = std::clamp(request_.analogueGain > 0 ? request_.analogueGain : 1.0, range.minGain, range.maxGain);
    }

    void setExposureControls(libcamera::ControlList& controls) const {
        controls.set(libcamera::controls::ExposureTime, static_cast<int32_t>(std::lround(settings_.exposure)));
        controls.set(libcamera::controls::AnalogueGain, static_cast<float>(settings_.gain));
    }

    void start() {
        if (request_.externalExposure) findExposureRange();
        camera_->requestCompleted.connect(this, &LibcameraStream::completed);
        camera_->disconnected.connect(this, &LibcameraStream::lost);
        connected_ = true;
        libcamera::ControlList controls(camera_->controls());
        if (request_.exposureUs > 0 || request_.analogueGain > 0) controls.set(libcamera::controls::AeEnable, false);
        if (request_.exposureUs > 0)
            controls.set(libcamera::controls::ExposureTime, static_cast<int32_t>(std::lround(request_.exposureUs)));
        if (request_.analogueGain > 0) controls.set(libcamera::controls::AnalogueGain, static_cast<float>(request_.analogueGain));
        if (exposureRange_) {
            controls.set(libcamera::controls::AeEnable, false);  // one loop for both cameras: ours
            setExposureControls(controls);
        }
        if (request_.fps > 0) {
            const int64_t frameUs = static_cast<int64_t>(std::lround(1e6 / request_.fps));
            controls.set(libcamera::controls::FrameDurationLimits, libcamera::Span<const int64_t, 2>({frameUs, frameUs}));
        }
        if (camera_->start(&controls) != 0) throw CaptureError("libcamera camera '" + name_ + "': start failed");
        started_ = true;
        for (auto& request : requests_)
            if (camera_->queueRequest(request.get()) != 0)
                throw CaptureError("libcamera camera '" + name_ + "': cannot queue a request");
    }

    // libcamera's thread.
    void completed(libcamera::Request* request) {
        if (request->status() == libcamera::Request::RequestCancelled) return;
        libcamera::FrameBuffer* buffer = request->buffers().begin()->second;
        const libcamera::FrameMetadata& meta = buffer->metadata();
        RawFrame frame;
        std::string failure;
        if (meta.status != libcamera::FrameMetadata::FrameSuccess) {
            failure = "libcamera camera '" + name_ + "': frame " + std::to_string(meta.sequence) + " failed";
        } else {
            const auto& plane = buffer->planes().at(0);
            const auto& map = maps_.at(plane.fd.get());
            try {
                frame.samples = unpackSamples(static_cast<const uint8_t*>(map.first) + plane.offset,
                                              meta.planes()[0].bytesused, request_.width, request_.height,
                                              request_.format, stride_);
            } catch (const std::exception& e) {
                failure = "libcamera camera '" + name_ + "': frame " + std::to_string(meta.sequence) + ": " + e.what();
            }
        }
        const libcamera::ControlList& metadata = request->metadata();
        const int64_t sensorNs = metadata.get(libcamera::controls::SensorTimestamp).value_or(static_cast<int64_t>(meta.timestamp));
        frame.captured.monotonicNs = sensorNs;
        frame.captured.wallNs = wallNsOf(sensorNs);
        frame.sensorSequence = meta.sequence;
        if (auto exposure = metadata.get(libcamera::controls::ExposureTime)) frame.controls.exposureUs = *exposure;
        if (auto gain = metadata.get(libcamera::controls::AnalogueGain)) frame.controls.analogueGain = *gain;
        {
            std::lock_guard lock(mutex_);
            if (!failure.empty()) failure_ = failure;
            else {
                if (frames_.size() >= 2) frames_.pop_front();  // the consumer is behind: keep the newest
                frames_.push_back(std::move(frame));
            }
        }
        wake_.notify_all();
        request->reuse(libcamera::Request::ReuseBuffers);
        {
            std::lock_guard lock(mutex_);
            if (pendingExposure_) setExposureControls(request->controls());
            pendingExposure_ = false;
        }
        camera_->queueRequest(request);
    }

    void lost() {
        {
            std::lock_guard lock(mutex_);
            disconnected_ = true;
        }
        wake_.notify_all();
    }

    void release() {
        if (started_) camera_->stop();
        started_ = false;
        if (connected_) {
            camera_->requestCompleted.disconnect(this);
            camera_->disconnected.disconnect(this);
        }
        connected_ = false;
        requests_.clear();
        for (const auto& [fd, map] : maps_) ::munmap(map.first, map.second);
        maps_.clear();
        if (allocator_ && stream_) allocator_->free(stream_);
        allocator_.reset();
        if (acquired_) camera_->release();
        acquired_ = false;
    }

    std::shared_ptr<LibcameraCameras> owner_;  // keeps the manager alive
    std::shared_ptr<libcamera::Camera> camera_;
    CameraRequest request_;
    std::string name_;
    std::unique_ptr<libcamera::CameraConfiguration> config_;
    libcamera::Stream* stream_ = nullptr;
    std::size_t stride_ = 0;
    std::unique_ptr<libcamera::FrameBufferAllocator> allocator_;
    std::map<int, std::pair<void*, std::size_t>> maps_;
    std::vector<std::unique_ptr<libcamera::Request>> requests_;
    bool acquired_ = false, connected_ = false, started_ = false;

    std::optional<ExposureRange> exposureRange_;  // set in start(), then read-only
    std::optional<SensorArea> sensorArea_;        // set in configure(), then read-only

    mutable std::mutex mutex_;
    std::condition_variable wake_;
    ExposureSettings settings_;     // guarded by mutex_
    bool pendingExposure_ = false;  // guarded by mutex_: settings_ not yet on a request
    std::deque<RawFrame> frames_;
    std::string failure_;
    bool disconnected_ = false;
};

}  // namespace

LibcameraCameras::LibcameraCameras() : impl_(std::make_unique<Impl>()) {}

LibcameraCameras::~LibcameraCameras() {
    if (impl_->manager) impl_->manager->stop();
}

std::shared_ptr<LibcameraCameras> LibcameraCameras::start() {
    // libcamera aborts the process when a second CameraManager is created while one exists,
    // so the one instance is shared while anybody holds it: the only process-wide state here,
    // and libcamera's rule, not ours.
    static std::mutex mutex;
    static std::weak_ptr<LibcameraCameras> running;
    std::lock_guard lock(mutex);
    if (auto existing = running.lock()) return existing;
    // libcamera logs every INFO line to stderr; keep its errors unless the user chose levels.
    ::setenv("LIBCAMERA_LOG_LEVELS", "*:ERROR", 0);
    std::shared_ptr<LibcameraCameras> cameras(new LibcameraCameras());  // private constructor
    cameras->impl_->manager = std::make_unique<libcamera::CameraManager>();
    const int result = cameras->impl_->manager->start();
    if (result != 0) {
        cameras->impl_->manager.reset();
        throw CaptureError(std::string("libcamera: camera manager failed to start (") + std::strerror(-result) + ")");
    }
    running = cameras;
    return cameras;
}

std::vector<std::string> LibcameraCameras::ids() const {
    std::vector<std::string> ids;
    for (const auto& camera : impl_->manager->cameras()) ids.push_back(camera->id());
    return ids;
}

std::string LibcameraCameras::resolve(const std::string& spec) const {
    const std::vector<std::string> present = ids();
    for (const auto& id : present)
        if (id == spec) return id;
    if (!spec.empty() && spec.find_first_not_of("0123456789") == std::string::npos && spec.size() < 4) {
        const std::size_t index = std::stoul(spec);
        if (index < present.size()) return present[index];
    }
    std::string available;
    for (std::size_t i = 0; i < present.size(); ++i)
        available += (i ? ", " : "") + std::to_string(i) + ": " + present[i];
    throw CaptureError("no camera '" + spec + "' (available: " + (available.empty() ? "none" : available) + ")");
}

std::unique_ptr<CameraStream> LibcameraCameras::open(const std::string& spec, const CameraRequest& request) {
    const std::string id = resolve(spec);
    std::shared_ptr<libcamera::Camera> camera = impl_->manager->get(id);
    if (!camera) throw CaptureError("no camera '" + spec + "' (it went away)");
    return std::make_unique<LibcameraStream>(shared_from_this(), std::move(camera), request);
}

}  // namespace stereoisp
