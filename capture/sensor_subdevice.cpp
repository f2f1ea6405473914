#include "capture/sensor_subdevice.h"

#include <linux/v4l2-subdev.h>

#include "capture/v4l2_formats.h"

namespace stereoisp {

std::vector<uint32_t> sensorBayerCodes(VideoDevices& devices, int fd) {
    std::vector<uint32_t> codes;
    for (uint32_t index = 0; index < 64; ++index) {
        v4l2_subdev_mbus_code_enum code {};
        code.pad = 0;
        code.index = index;
        code.which = V4L2_SUBDEV_FORMAT_ACTIVE;
        if (devices.ioctl(fd, VIDIOC_SUBDEV_ENUM_MBUS_CODE, &code) < 0) break;
        if (bayerFormatForMediaBus(code.code)) codes.push_back(code.code);
    }
    return codes;
}

std::vector<cv::Size> sensorModeSizes(VideoDevices& devices, int fd, uint32_t code) {
    std::vector<cv::Size> sizes;
    for (uint32_t index = 0; index < 64; ++index) {
        v4l2_subdev_frame_size_enum size {};
        size.index = index;
        size.pad = 0;
        size.code = code;
        size.which = V4L2_SUBDEV_FORMAT_ACTIVE;
        if (devices.ioctl(fd, VIDIOC_SUBDEV_ENUM_FRAME_SIZE, &size) < 0) break;
        sizes.emplace_back(static_cast<int>(size.max_width), static_cast<int>(size.max_height));
    }
    return sizes;
}

std::optional<SensorMode> currentSensorMode(VideoDevices& devices, int fd) {
    v4l2_subdev_format fmt {};
    fmt.which = V4L2_SUBDEV_FORMAT_ACTIVE;
    fmt.pad = 0;
    if (devices.ioctl(fd, VIDIOC_SUBDEV_G_FMT, &fmt) < 0) return std::nullopt;
    return SensorMode{{static_cast<int>(fmt.format.width), static_cast<int>(fmt.format.height)}, fmt.format.code};
}

std::optional<SensorArea> sensorCrop(VideoDevices& devices, int fd) {
    auto selection = [&](uint32_t target) -> std::optional<cv::Rect> {
        v4l2_subdev_selection sel {};
        sel.which = V4L2_SUBDEV_FORMAT_ACTIVE;
        sel.pad = 0;
        sel.target = target;
        if (devices.ioctl(fd, VIDIOC_SUBDEV_G_SELECTION, &sel) < 0) return std::nullopt;
        return cv::Rect(sel.r.left, sel.r.top, static_cast<int>(sel.r.width), static_cast<int>(sel.r.height));
    };
    const auto crop = selection(V4L2_SEL_TGT_CROP);
    auto active = selection(V4L2_SEL_TGT_CROP_DEFAULT);
    if (!active) active = selection(V4L2_SEL_TGT_CROP_BOUNDS);
    if (!crop || !active) return std::nullopt;
    return SensorArea{active->size(), {crop->x - active->x, crop->y - active->y, crop->width, crop->height}};
}

std::string sizeList(const std::vector<cv::Size>& sizes) {
    std::string text;
    for (const cv::Size& size : sizes)
        text += (text.empty() ? "" : ", ") + std::to_string(size.width) + "x" + std::to_string(size.height);
    return text;
}

}  // namespace stereoisp
