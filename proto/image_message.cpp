#include "proto/image_message.h"

#include <cstring>
#include <stdexcept>

namespace stereoisp {
namespace {

struct EncodingType {
    const char* name;
    int type;
};
constexpr EncodingType kEncodings[] = {
    {"rgb8", CV_8UC3}, {"rgb16", CV_16UC3}, {"32FC1", CV_32FC1}, {"mono8", CV_8UC1}, {"mono16", CV_16UC1},
};

}  // namespace

void encodeImage(const cv::Mat& image, v1::Image& message) {
    const char* encoding = nullptr;
    for (const auto& entry : kEncodings)
        if (entry.type == image.type()) encoding = entry.name;
    if (!encoding) throw std::invalid_argument("no message encoding for OpenCV type " + std::to_string(image.type()));
    const std::size_t step = image.cols * image.elemSize();
    message.set_width(static_cast<uint32_t>(image.cols));
    message.set_height(static_cast<uint32_t>(image.rows));
    message.set_step(static_cast<uint32_t>(step));
    message.set_encoding(encoding);
    std::string* data = message.mutable_data();
    if (image.isContinuous()) {
        data->assign(reinterpret_cast<const char*>(image.data), step * image.rows);  // no zero fill first
        return;
    }
    data->resize(step * image.rows);
    for (int y = 0; y < image.rows; ++y)
        std::memcpy(data->data() + y * step, image.ptr(y), step);
}

cv::Mat decodeImage(const v1::Image& message) {
    int type = -1;
    for (const auto& entry : kEncodings)
        if (message.encoding() == entry.name) type = entry.type;
    if (type < 0) throw std::invalid_argument("unknown image encoding '" + message.encoding() + "'");
    const int width = static_cast<int>(message.width()), height = static_cast<int>(message.height());
    const std::size_t rowBytes = static_cast<std::size_t>(width) * CV_ELEM_SIZE(type);
    if (width <= 0 || height <= 0 || message.step() < rowBytes ||
        message.data().size() != static_cast<std::size_t>(message.step()) * height)
        throw std::invalid_argument("image message " + std::to_string(width) + "x" + std::to_string(height) + " " +
                                    message.encoding() + " holds " + std::to_string(message.data().size()) +
                                    " bytes, expected " + std::to_string(static_cast<std::size_t>(message.step()) * height));
    cv::Mat image(height, width, type);
    for (int y = 0; y < height; ++y)
        std::memcpy(image.ptr(y), message.data().data() + static_cast<std::size_t>(y) * message.step(), rowBytes);
    return image;
}

}  // namespace stereoisp
