#include "isp/lens_shading.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace stereoisp {

namespace {

const char* const kChannelNames[3] = {"red", "green", "blue"};

std::string sizeText(const cv::Size& size) { return std::to_string(size.width) + "x" + std::to_string(size.height); }

// For every pixel along an axis of `pixels`, the cell centres its gain is made of and their
// weights: linear between the two centres it lies between; in the outer half cells, where a
// lens falls off fastest, a quadratic through the last three (a straight line from the last
// two left the corners of a strong vignette 4 % short on a 16x12 table).
struct Tap {
    std::array<int, 3> cells;
    std::array<float, 3> weights;
};
// u: the position along the axis in cell-centre units (0 = the first cell's centre).
Tap tapAt(double u, int cells) {
    if (cells >= 3 && (u < 0 || u > cells - 1)) {
        const int first = u < 0 ? 0 : cells - 3;
        const double t = u - first;  // Lagrange weights on first, first + 1, first + 2
        return {{first, first + 1, first + 2},
                {static_cast<float>((t - 1) * (t - 2) / 2), static_cast<float>(-t * (t - 2)), static_cast<float>(t * (t - 1) / 2)}};
    }
    const int lower = std::clamp(static_cast<int>(std::floor(u)), 0, cells - 2);
    const double t = u - lower;
    return {{lower, lower + 1, lower + 1}, {static_cast<float>(1 - t), static_cast<float>(t), 0.f}};
}
struct Taps {
    std::vector<std::array<int, 3>> cells;
    std::vector<std::array<float, 3>> weights;
};
Taps interpolationTaps(int pixels, int cells) {
    Taps taps{std::vector<std::array<int, 3>>(pixels), std::vector<std::array<float, 3>>(pixels)};
    for (int x = 0; x < pixels; ++x) {
        const Tap tap = tapAt((x + 0.5) * cells / pixels - 0.5, cells);
        taps.cells[x] = tap.cells;
        taps.weights[x] = tap.weights;
    }
    return taps;
}

}  // namespace

void validateLensShading(const LensShading& shading) {
    if (shading.imageSize.width <= 0 || shading.imageSize.height <= 0)
        throw std::invalid_argument("lens shading: the image size is empty");
    const cv::Size grid = shading.grid();
    if (grid.width < 2 || grid.height < 2)
        throw std::invalid_argument("lens shading: " + sizeText(grid) + " cells; at least 2x2 are needed");
    if (grid.width > shading.imageSize.width || grid.height > shading.imageSize.height)
        throw std::invalid_argument("lens shading: " + sizeText(grid) + " cells for a " + sizeText(shading.imageSize) +
                                    " frame");
    for (int c = 0; c < 3; ++c) {
        const cv::Mat& gains = shading.gains[c];
        if (gains.type() != CV_32FC1 || gains.size() != grid)
            throw std::invalid_argument(std::string("lens shading: the ") + kChannelNames[c] + " table is not " +
                                        sizeText(grid) + " gains like the red one");
        for (int i = 0; i < gains.rows; ++i)
            for (int j = 0; j < gains.cols; ++j) {
                const float g = gains.at<float>(i, j);
                if (!std::isfinite(g) || g < 1 / kMaxLensShadingGain || g > kMaxLensShadingGain)
                    throw std::invalid_argument(std::string("lens shading: ") + kChannelNames[c] + " gain " +
                                                std::to_string(g) + " at cell (" + std::to_string(j) + ", " +
                                                std::to_string(i) + ") is not a gain between 1/16 and 16");
            }
    }
}

cv::Mat lensShadingGainMap(const LensShading& shading) {
    validateLensShading(shading);
    const cv::Size size = shading.imageSize, grid = shading.grid();
    const Taps across = interpolationTaps(size.width, grid.width), down = interpolationTaps(size.height, grid.height);
    cv::Mat rows(grid.height, size.width, CV_32FC3);  // the tables interpolated along their rows first
    for (int i = 0; i < grid.height; ++i) {
        auto* out = rows.ptr<cv::Vec3f>(i);
        for (int c = 0; c < 3; ++c) {
            const float* cells = shading.gains[c].ptr<float>(i);
            for (int x = 0; x < size.width; ++x) {
                const auto& j = across.cells[x];
                const auto& w = across.weights[x];
                out[x][c] = w[0] * cells[j[0]] + w[1] * cells[j[1]] + w[2] * cells[j[2]];
            }
        }
    }
    const float low = static_cast<float>(1 / kMaxLensShadingGain), high = static_cast<float>(kMaxLensShadingGain);
    cv::Mat map(size, CV_32FC3);
    for (int y = 0; y < size.height; ++y) {
        const auto& i = down.cells[y];
        const auto& w = down.weights[y];
        const float* r0 = rows.ptr<float>(i[0]);
        const float* r1 = rows.ptr<float>(i[1]);
        const float* r2 = rows.ptr<float>(i[2]);
        float* out = map.ptr<float>(y);
        for (int k = 0; k < 3 * size.width; ++k) out[k] = std::clamp(w[0] * r0[k] + w[1] * r1[k] + w[2] * r2[k], low, high);
    }
    return map;
}

cv::Mat lensShadingMosaicGains(const LensShading& shading, const BayerFormat& format) {
    const cv::Mat map = lensShadingGainMap(shading);
    cv::Mat gains(map.size(), CV_32FC1);
    for (int y = 0; y < map.rows; ++y) {
        const auto* in = map.ptr<cv::Vec3f>(y);
        float* out = gains.ptr<float>(y);
        const int even = static_cast<int>(format.colourAt(0, y)), odd = static_cast<int>(format.colourAt(1, y));
        for (int x = 0; x < map.cols; ++x) out[x] = in[x][(x & 1) ? odd : even];
    }
    return gains;
}

WarpedView shadedLikePrimary(const WarpedView& warped, const cv::Mat& primaryGains, const NoiseParams& noise) {
    if (warped.sourceGains.empty()) return warped;
    CV_Assert(warped.sourceGains.size() == warped.mosaic.size() && primaryGains.size() == warped.mosaic.size() &&
              warped.sourceGains.type() == CV_32FC1 && primaryGains.type() == CV_32FC1);
    WarpedView shaded = warped;
    shaded.mosaic = cv::Mat(warped.mosaic.size(), CV_32FC1);
    shaded.noiseScale = cv::Mat(warped.mosaic.size(), CV_32FC1);
    shaded.sourceGains.release();
    const float a = static_cast<float>(noise.a), b = static_cast<float>(noise.b);
    for (int y = 0; y < warped.mosaic.rows; ++y) {
        const float* in = warped.mosaic.ptr<float>(y);
        const float* source = warped.sourceGains.ptr<float>(y);
        const float* target = primaryGains.ptr<float>(y);
        const uint8_t* valid = warped.valid.ptr<uint8_t>(y);
        const float* scale = warped.noiseScale.empty() ? nullptr : warped.noiseScale.ptr<float>(y);
        float* out = shaded.mosaic.ptr<float>(y);
        float* outScale = shaded.noiseScale.ptr<float>(y);
        for (int x = 0; x < warped.mosaic.cols; ++x) {
            const float interpolation = scale ? scale[x] : 1.f;
            // Where there is no sample the warp left 0 and a unit scale; they stay.
            const float r = valid[x] && target[x] > 0.f ? source[x] / target[x] : 1.f;
            out[x] = in[x] * r;
            // A sample s scaled by r has variance r^2 (a s + b) = r a (r s) + r^2 b, where the
            // noise model gives a (r s) + b at its new level.
            const float level = std::max(out[x], 0.f);
            const float model = a * level + b;
            outScale[x] = interpolation * (model > 0.f ? (r * a * level + r * r * b) / model : 1.f);
        }
    }
    return shaded;
}

LensShading lensShadingOverArea(const LensShading& whole, const SensorArea& area, const cv::Size& frameSize) {
    validateLensShading(whole);
    validateSensorArea(area, frameSize);
    const cv::Size grid = whole.grid();
    LensShading mapped;
    mapped.imageSize = frameSize;
    for (int c = 0; c < 3; ++c) mapped.gains[c] = cv::Mat(grid, CV_32FC1);
    const float low = static_cast<float>(1 / kMaxLensShadingGain), high = static_cast<float>(kMaxLensShadingGain);
    for (int i = 0; i < grid.height; ++i)
        for (int j = 0; j < grid.width; ++j) {
            // The new cell's centre on the array, then the whole table's gain there, interpolated as
            // lensShadingGainMap does.
            const cv::Point2d centre((j + 0.5) * frameSize.width / grid.width, (i + 0.5) * frameSize.height / grid.height);
            const cv::Point2d onArray = area.arrayFraction(centre, frameSize);
            const Tap across = tapAt(onArray.x * grid.width - 0.5, grid.width);
            const Tap down = tapAt(onArray.y * grid.height - 0.5, grid.height);
            for (int c = 0; c < 3; ++c) {
                double gain = 0;
                for (int a = 0; a < 3; ++a)
                    for (int b = 0; b < 3; ++b)
                        gain += down.weights[a] * across.weights[b] * whole.gains[c].at<float>(down.cells[a], across.cells[b]);
                mapped.gains[c].at<float>(i, j) = std::clamp(static_cast<float>(gain), low, high);
            }
        }
    return mapped;
}

LensShadingFit measureLensShading(const std::vector<cv::Mat>& flatFields, const BayerFormat& format,
                                  const cv::Size& grid, double maxGain) {
    if (flatFields.empty()) throw std::runtime_error("lens shading: no flat-field frames");
    if (!(maxGain > 1 && maxGain <= kMaxLensShadingGain))
        throw std::runtime_error("lens shading: the largest gain must lie in (1, 16]");
    const cv::Size size = flatFields.front().size();
    for (std::size_t f = 0; f < flatFields.size(); ++f)
        if (flatFields[f].type() != CV_32FC1 || flatFields[f].size() != size)
            throw std::runtime_error("lens shading: flat-field frame " + std::to_string(f) + " is " +
                                     sizeText(flatFields[f].size()) + ", the first " + sizeText(size));
    // A cell needs a few samples of every colour (a 2x2 CFA tile holds one red, one blue).
    if (grid.width < 2 || grid.height < 2 || size.width / grid.width < 4 || size.height / grid.height < 4)
        throw std::runtime_error("lens shading: " + sizeText(grid) + " cells do not fit a " + sizeText(size) +
                                 " frame (at least 2x2 cells of 4x4 pixels)");
    cv::Mat mean = cv::Mat::zeros(size, CV_64FC1);
    for (const cv::Mat& frame : flatFields) cv::add(mean, frame, mean, cv::noArray(), CV_64F);
    mean /= static_cast<double>(flatFields.size());

    // Per cell and colour: sum, count, and the samples near white (clipped: their mean lies).
    std::array<cv::Mat, 3> sums, counts;
    for (int c = 0; c < 3; ++c) sums[c] = cv::Mat::zeros(grid, CV_64FC1), counts[c] = cv::Mat::zeros(grid, CV_64FC1);
    cv::Mat clipped = cv::Mat::zeros(grid, CV_64FC1), samples = cv::Mat::zeros(grid, CV_64FC1);
    for (int y = 0; y < size.height; ++y) {
        const int i = y * grid.height / size.height;
        const double* row = mean.ptr<double>(y);
        for (int x = 0; x < size.width; ++x) {
            const int j = x * grid.width / size.width, c = static_cast<int>(format.colourAt(x, y));
            sums[c].at<double>(i, j) += row[x];
            counts[c].at<double>(i, j) += 1;
            samples.at<double>(i, j) += 1;
            if (row[x] >= 0.95) clipped.at<double>(i, j) += 1;
        }
    }
    std::array<cv::Mat, 3> cellMeans;
    for (int c = 0; c < 3; ++c) cv::divide(sums[c], counts[c], cellMeans[c]);
    int clippedCells = 0;
    for (int i = 0; i < grid.height; ++i)
        for (int j = 0; j < grid.width; ++j) clippedCells += clipped.at<double>(i, j) > 0.01 * samples.at<double>(i, j);
    if (clippedCells > 0)
        throw std::runtime_error("lens shading: the flat field is clipped in " + std::to_string(clippedCells) +
                                 " of " + std::to_string(grid.area()) +
                                 " cells (samples at white); capture it with a shorter exposure or less light");
    cv::Point brightest;
    double reference = 0;
    cv::minMaxLoc(cellMeans[1], nullptr, &reference, nullptr, &brightest);
    if (!(reference >= 0.02))
        throw std::runtime_error("lens shading: the flat field is too dark to measure (green " +
                                 std::to_string(reference) +
                                 " of white in its brightest cell, at least 0.02 needed); expose it longer or light it more");

    LensShadingFit fit;
    fit.shading.imageSize = size;
    fit.referenceLevel = reference;
    for (int c = 0; c < 3; ++c) {
        const double ref = cellMeans[c].at<double>(brightest);
        cv::Mat& gains = fit.shading.gains[c];
        gains.create(grid, CV_32FC1);
        for (int i = 0; i < grid.height; ++i)
            for (int j = 0; j < grid.width; ++j) {
                const double level = cellMeans[c].at<double>(i, j);
                double gain = level > 0 && ref > 0 ? ref / level : maxGain;
                if (gain >= maxGain || gain <= 1 / maxGain) ++fit.clampedCells;
                gain = std::clamp(gain, 1 / maxGain, maxGain);
                gains.at<float>(i, j) = static_cast<float>(gain);
                fit.largestGain = std::max(fit.largestGain, gain);
            }
    }
    // Second differences along each axis, relative: the smooth fall-off of a lens leaves them
    // well under 1 %; texture in the capture does not.
    double squares = 0;
    int terms = 0;
    for (int c = 0; c < 3; ++c) {
        const cv::Mat& g = fit.shading.gains[c];
        for (int i = 0; i < grid.height; ++i)
            for (int j = 0; j < grid.width; ++j) {
                const float centre = g.at<float>(i, j);
                if (j > 0 && j + 1 < grid.width) {
                    const double d = (g.at<float>(i, j - 1) + g.at<float>(i, j + 1)) / (2 * centre) - 1;
                    squares += d * d, ++terms;
                }
                if (i > 0 && i + 1 < grid.height) {
                    const double d = (g.at<float>(i - 1, j) + g.at<float>(i + 1, j)) / (2 * centre) - 1;
                    squares += d * d, ++terms;
                }
            }
    }
    fit.roughness = std::sqrt(squares / terms);
    return fit;
}

bool lensShadingFileHasCamera(const std::string& path, const std::string& camera) {
    try {
        cv::FileStorage file(path, cv::FileStorage::READ);
        return file.isOpened() && !file[camera].empty();
    } catch (const cv::Exception&) {
        return false;
    }
}

LensShading readLensShading(const std::string& path, const std::string& camera, const cv::Size& sensorSize) {
    cv::FileStorage file;
    try {
        if (!file.open(path, cv::FileStorage::READ)) throw std::runtime_error(path + ": cannot read the lens shading file");
    } catch (const cv::Exception& e) {
        throw std::runtime_error(path + ": not a lens shading file (" + e.err + ")");
    }
    const cv::FileNode node = file[camera];
    if (node.empty() || !node.isMap())
        throw std::runtime_error(path + ": no `" + camera + "` camera in the lens shading file");
    LensShading shading;
    try {
        shading.imageSize = {static_cast<int>(node["image_width"]), static_cast<int>(node["image_height"])};
        for (int c = 0; c < 3; ++c) {
            cv::Mat gains;
            node[kChannelNames[c]] >> gains;
            if (gains.empty())
                throw std::runtime_error(path + ": `" + camera + "` has no " + kChannelNames[c] + " gains");
            gains.convertTo(shading.gains[c], CV_32F);
        }
    } catch (const cv::Exception& e) {
        throw std::runtime_error(path + ": the `" + camera + "` lens shading cannot be read (" + e.err + ")");
    }
    try {
        validateLensShading(shading);
    } catch (const std::invalid_argument& e) {
        throw std::runtime_error(path + " (" + camera + "): " + e.what());
    }
    if (!sensorSize.empty() && sensorSize != shading.imageSize)
        throw std::runtime_error(path + ": the lens shading describes " + sizeText(shading.imageSize) +
                                 " frames, the sensor delivers " + sizeText(sensorSize));
    return shading;
}

void writeLensShading(const std::string& path, const LensShading& primary, const LensShading& secondary,
                      const std::string& comment) {
    validateLensShading(primary);
    validateLensShading(secondary);
    // Written beside and renamed: a failed write leaves an older file as it was.
    const std::string partial = path + ".partial";
    cv::FileStorage file(partial, cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
    if (!file.isOpened()) throw std::runtime_error(path + ": cannot write the lens shading file");
    if (!comment.empty()) file.writeComment(comment);
    for (const auto& [name, shading] : {std::pair{"primary", &primary}, std::pair{"secondary", &secondary}}) {
        file << name << "{";
        file << "image_width" << shading->imageSize.width << "image_height" << shading->imageSize.height;
        for (int c = 0; c < 3; ++c) file << kChannelNames[c] << shading->gains[c];
        file << "}";
    }
    file.release();
    if (std::rename(partial.c_str(), path.c_str()) != 0) {
        std::remove(partial.c_str());
        throw std::runtime_error(path + ": cannot write the lens shading file");
    }
}

}  // namespace stereoisp
