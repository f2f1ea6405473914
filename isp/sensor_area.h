#pragma once
// Where a frame lies on its sensor. A sensor mode reads a rectangle of the active pixel array
// (its analogue crop: an IMX219's 640x480 mode reads the centre 1280x960, binned 2x2) and may
// bin or scale it down to the frame's size. Tables measured over the whole array, e.g. a tuning
// file's lens shading, must be mapped through this onto a cropped mode's frames: the corners of
// a 1080p crop are not the lens's corners.
//
// Sources: a V4L2 sensor sub-device's selection rectangles (CROP within CROP_DEFAULT), a
// libcamera camera's ScalerCropMaximum within PixelArrayActiveAreas, a recording's header.

#include <stdexcept>
#include <string>

#include <opencv2/core.hpp>

namespace stereoisp {

struct SensorArea {
    cv::Size activeArray;  // the sensor's active pixels
    cv::Rect crop;         // the part a frame is read from, within activeArray (origin at its top left)

    bool coversWholeArray() const { return crop == cv::Rect({0, 0}, activeArray); }
    // Where a point of a frame of frameSize (pixel coordinates, continuous: the first pixel's
    // centre is 0.5) lies on the active array, as a fraction of its width and height.
    cv::Point2d arrayFraction(const cv::Point2d& framePoint, const cv::Size& frameSize) const {
        return {(crop.x + framePoint.x * crop.width / frameSize.width) / activeArray.width,
                (crop.y + framePoint.y * crop.height / frameSize.height) / activeArray.height};
    }
    std::string toString() const {
        return std::to_string(crop.width) + "x" + std::to_string(crop.height) + " at (" + std::to_string(crop.x) +
               ", " + std::to_string(crop.y) + ") of " + std::to_string(activeArray.width) + "x" +
               std::to_string(activeArray.height);
    }
};

inline bool operator==(const SensorArea& a, const SensorArea& b) {
    return a.activeArray == b.activeArray && a.crop == b.crop;
}
inline bool operator!=(const SensorArea& a, const SensorArea& b) { return !(a == b); }

// Throws std::invalid_argument naming the problem: an empty or implausible array (over 65536
// pixels a side), a crop empty or outside the array, or a frame larger than its crop (sensors
// bin and scale down, never up).
inline void validateSensorArea(const SensorArea& area, const cv::Size& frameSize) {
    const cv::Size& array = area.activeArray;
    if (array.width <= 0 || array.height <= 0 || array.width > 65536 || array.height > 65536)
        throw std::invalid_argument("sensor area: an active array of " + std::to_string(array.width) + "x" +
                                    std::to_string(array.height) + " pixels");
    if (area.crop.width <= 0 || area.crop.height <= 0 || (area.crop & cv::Rect({0, 0}, array)) != area.crop)
        throw std::invalid_argument("sensor area: the crop " + area.toString() + " is not inside the active array");
    if (frameSize.width > area.crop.width || frameSize.height > area.crop.height)
        throw std::invalid_argument("sensor area: " + std::to_string(frameSize.width) + "x" +
                                    std::to_string(frameSize.height) + " frames from a " +
                                    std::to_string(area.crop.width) + "x" + std::to_string(area.crop.height) +
                                    " crop (a sensor does not scale up)");
}

}  // namespace stereoisp
