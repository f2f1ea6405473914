#include "capture/device_list.h"

#include <cerrno>
#include <cstring>
#include <sstream>

#include <fcntl.h>
#include <linux/videodev2.h>

#include "capture/media_pipeline.h"
#include "capture/sensor_gain_law.h"
#include "capture/sensor_subdevice.h"
#include "capture/v4l2_formats.h"

namespace stereoisp {
namespace {

std::string text(const uint8_t* bytes, std::size_t size) {
    return std::string(reinterpret_cast<const char*>(bytes), strnlen(reinterpret_cast<const char*>(bytes), size));
}

std::string intervals(VideoDevices& devices, int fd, uint32_t fourcc, unsigned width, unsigned height) {
    std::string rates;
    for (uint32_t i = 0;; ++i) {
        v4l2_frmivalenum ival {};
        ival.index = i;
        ival.pixel_format = fourcc;
        ival.width = width;
        ival.height = height;
        if (devices.ioctl(fd, VIDIOC_ENUM_FRAMEINTERVALS, &ival) < 0) break;
        if (ival.type != V4L2_FRMIVAL_TYPE_DISCRETE || ival.discrete.numerator == 0) break;
        std::ostringstream rate;
        rate << static_cast<double>(ival.discrete.denominator) / ival.discrete.numerator;
        rates += (rates.empty() ? "" : ", ") + rate.str();
    }
    return rates.empty() ? "" : " (" + rates + " fps)";
}

std::vector<std::string> sizes(VideoDevices& devices, int fd, uint32_t fourcc) {
    std::vector<std::string> out;
    for (uint32_t i = 0;; ++i) {
        v4l2_frmsizeenum size {};
        size.index = i;
        size.pixel_format = fourcc;
        if (devices.ioctl(fd, VIDIOC_ENUM_FRAMESIZES, &size) < 0) break;
        if (size.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
            out.push_back(std::to_string(size.discrete.width) + "x" + std::to_string(size.discrete.height) +
                          intervals(devices, fd, fourcc, size.discrete.width, size.discrete.height));
        } else {
            const auto& s = size.stepwise;
            out.push_back(std::to_string(s.min_width) + "x" + std::to_string(s.min_height) + " - " +
                          std::to_string(s.max_width) + "x" + std::to_string(s.max_height) + " step " +
                          std::to_string(s.step_width) + "x" + std::to_string(s.step_height));
            break;
        }
    }
    return out;
}

}  // namespace

std::vector<VideoDeviceInfo> listVideoDevices(VideoDevices& devices) {
    std::vector<VideoDeviceInfo> list;
    for (const std::string& path : devices.listNodes()) {
        VideoDeviceInfo info;
        info.path = path;
        const int fd = devices.open(path, O_RDWR | O_NONBLOCK | O_CLOEXEC);
        if (fd < 0) {
            info.error = std::string("cannot open (") + std::strerror(errno) + ")";
            list.push_back(info);
            continue;
        }
        v4l2_capability cap {};
        if (devices.ioctl(fd, VIDIOC_QUERYCAP, &cap) < 0) {
            info.error = std::string("not a V4L2 device (") + std::strerror(errno) + ")";
        } else {
            info.driver = text(cap.driver, sizeof cap.driver);
            info.card = text(cap.card, sizeof cap.card);
            info.bus = text(cap.bus_info, sizeof cap.bus_info);
            const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
            info.multiPlanar = !(caps & V4L2_CAP_VIDEO_CAPTURE) && (caps & V4L2_CAP_VIDEO_CAPTURE_MPLANE);
            info.capture = (caps & (V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_VIDEO_CAPTURE_MPLANE)) != 0;
            info.streaming = (caps & V4L2_CAP_STREAMING) != 0;
            const uint32_t type = info.multiPlanar ? V4L2_BUF_TYPE_VIDEO_CAPTURE_MPLANE : V4L2_BUF_TYPE_VIDEO_CAPTURE;
            for (uint32_t i = 0; info.capture; ++i) {
                v4l2_fmtdesc desc {};
                desc.index = i;
                desc.type = type;
                if (devices.ioctl(fd, VIDIOC_ENUM_FMT, &desc) < 0) break;
                VideoFormatInfo format;
                format.fourcc = desc.pixelformat;
                format.description = text(desc.description, sizeof desc.description);
                format.bayer = bayerFormatForV4l2(desc.pixelformat);
                format.sizes = sizes(devices, fd, desc.pixelformat);
                info.formats.push_back(format);
            }
        }
        devices.close(fd);
        if (info.capture)
            if (const auto pipeline = findMediaPipeline(devices, path)) info.pipeline = pipeline->describe();
        list.push_back(info);
    }
    return list;
}

std::string formatDeviceList(const std::vector<VideoDeviceInfo>& devices) {
    std::ostringstream out;
    if (devices.empty()) out << "no V4L2 video devices (/dev/video*)\n";
    for (const auto& device : devices) {
        out << device.path;
        if (!device.error.empty()) {
            out << ": " << device.error << "\n";
            continue;
        }
        out << ": " << device.card << " (" << device.driver << ", " << device.bus << ")";
        if (!device.capture) {
            out << ", not a capture device\n";
            continue;
        }
        out << (device.multiPlanar ? ", multi-planar" : ", single-planar")
            << (device.streaming ? "" : ", NO streaming I/O") << "\n";
        bool anyBayer = false;
        for (const auto& format : device.formats) {
            out << "  " << fourccText(format.fourcc) << "  " << (format.bayer ? format.bayer->toString() : "-") << "  "
                << format.description << "\n";
            anyBayer |= format.bayer.has_value();
            for (const auto& size : format.sizes) out << "        " << size << "\n";
        }
        if (!anyBayer) out << "  (no raw Bayer format: stereoispd cannot use this node)\n";
        if (!device.pipeline.empty())
            out << "  media pipeline: " << device.pipeline << "\n    (stereoispd enables its links and sets the stages' "
                << "pads to the sensor's mode; --v4l2-pipeline off leaves them to media-ctl)\n";
    }
    return out.str();
}

std::string formatSubdeviceList(VideoDevices& devices) {
    const std::vector<std::string> nodes = devices.listSubdevices();
    if (nodes.empty()) return "";
    std::ostringstream out;
    out << "sub-devices (--v4l2-controls takes the two sensors'):\n";
    for (const std::string& node : nodes) {
        const std::string name = devices.entityName(node);
        out << "  " << node << ": " << (name.empty() ? "(no name)" : name);
        if (const auto law = SensorGainLaw::forSensor(name)) out << ", gain codes " << law->description();
        out << "\n";
        // A sensor's modes, so that --width / --height can name one (stereoispd sets it).
        const int fd = devices.open(node, O_RDWR | O_CLOEXEC);
        if (fd < 0) {
            out << "    cannot open (" << std::strerror(errno) << ")\n";
            continue;
        }
        for (const uint32_t code : sensorBayerCodes(devices, fd))
            out << "    " << bayerFormatForMediaBus(code)->toString() << " modes: " << sizeList(sensorModeSizes(devices, fd, code))
                << "\n";
        if (const auto mode = currentSensorMode(devices, fd)) {
            const auto bayer = bayerFormatForMediaBus(mode->code);
            out << "    now " << mode->size.width << "x" << mode->size.height << " " << (bayer ? bayer->toString() : "non-Bayer");
            if (const auto crop = sensorCrop(devices, fd)) out << ", read from " << crop->toString() << " active pixels";
            out << "\n";
        }
        devices.close(fd);
    }
    return out.str();
}

}  // namespace stereoisp
