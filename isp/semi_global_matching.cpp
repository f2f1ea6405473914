#include "isp/semi_global_matching.h"

#include <algorithm>
#include <limits>
#include <stdexcept>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "isp/vector_clones.h"

namespace stereoisp {

namespace {

using Cost = int16_t;
// Out-of-range neighbours of a path's cost vector: never the minimum, and a penalty added to
// it stays inside int16.
constexpr Cost kSentinel = 0x3FFF;
// The sum of the four paths stays below this (the options are checked for it).
constexpr Cost kPathSumLimit = 0x7FFF;
// The local means are floored here (a twentieth of mid-grey in the square-rooted image) so that
// the ratio stays finite in black areas.
constexpr float kMeanFloor = 0.02f;

// The lowest and highest value of the linear interpolation within half a pixel of each sample
// (Birchfield and Tomasi 1998).
void halfPixelRange(const float* row, int width, float* low, float* high) {
    for (int x = 0; x < width; ++x) {
        const float c = row[x];
        const float a = 0.5f * (c + row[std::max(x - 1, 0)]);
        const float b = 0.5f * (c + row[std::min(x + 1, width - 1)]);
        low[x] = std::min(c, std::min(a, b));
        high[x] = std::max(c, std::max(a, b));
    }
}

// One step of a path: L(p, d) = C(p, d) + min(L(p-r, d), L(p-r, d+-1) + P1, min L(p-r) + P2)
// - min L(p-r). `previous` has a sentinel at [-1] and [disparities]. Returns min L(p).
__attribute__((always_inline)) inline Cost pathStep(const Cost* __restrict cost, const Cost* __restrict previous,
                                                    Cost previousMin, Cost* __restrict out, int disparities, Cost p1,
                                                    Cost p2) {
    const Cost jump = static_cast<Cost>(previousMin + p2);
    Cost lowest = kSentinel;
    for (int d = 0; d < disparities; ++d) {
        const Cost neighbours = static_cast<Cost>(std::min(previous[d - 1], previous[d + 1]) + p1);
        const Cost best = std::min(std::min(previous[d], neighbours), jump);
        const Cost value = static_cast<Cost>(cost[d] + best - previousMin);
        out[d] = value;
        lowest = std::min(lowest, value);
    }
    return lowest;
}

__attribute__((always_inline)) inline Cost startPath(const Cost* __restrict cost, Cost* __restrict out,
                                                     int disparities) {
    Cost lowest = kSentinel;
    for (int d = 0; d < disparities; ++d) {
        out[d] = cost[d];
        lowest = std::min(lowest, cost[d]);
    }
    return lowest;
}

// A path's cost vectors for the pixels of one row, each with a sentinel on both sides, and
// their minima.
struct PathRow {
    PathRow(int width, int disparities)
        : stride(disparities + 2), values(static_cast<size_t>(width) * stride, kSentinel), minima(width, 0) {}
    Cost* at(int u) { return values.data() + static_cast<size_t>(u) * stride + 1; }
    size_t stride;
    std::vector<Cost> values;
    std::vector<Cost> minima;
};

// The vertical path that runs down (direction +1) or up (-1) the image and the horizontal one
// that runs right (+1) or left (-1), in one sweep over the rows: `take(v, u, horizontal,
// vertical)` receives each pixel's two cost vectors, `rowDone(v)` follows each row.
template <typename Take, typename RowDone>
__attribute__((always_inline)) inline void aggregateSweep(const Cost* cost, int width, int height, int disparities,
                                                          int direction, Cost p1, Cost p2, Take take, RowDone rowDone) {
    PathRow above(width, disparities), here(width, disparities);
    PathRow left(1, disparities), current(1, disparities);
    for (int step = 0; step < height; ++step) {
        const int v = direction > 0 ? step : height - 1 - step;
        for (int i = 0; i < width; ++i) {
            const int u = direction > 0 ? i : width - 1 - i;
            const Cost* c = cost + (static_cast<size_t>(v) * width + u) * disparities;
            std::swap(left, current);
            Cost* h = current.at(0);
            current.minima[0] = i == 0 ? startPath(c, h, disparities)
                                       : pathStep(c, left.at(0), left.minima[0], h, disparities, p1, p2);
            Cost* vertical = here.at(u);
            here.minima[u] = step == 0 ? startPath(c, vertical, disparities)
                                       : pathStep(c, above.at(u), above.minima[u], vertical, disparities, p1, p2);
            take(v, u, h, vertical);
        }
        rowDone(v);
        std::swap(above, here);
    }
}

STEREOISP_VECTOR_CLONES void lowerOf(Cost* __restrict out, const Cost* __restrict other, size_t count) {
    for (size_t i = 0; i < count; ++i) out[i] = std::min(out[i], other[i]);
}

// Sum of each disparity's cost over `window` pixels of a row, borders replicated.
void horizontalBoxSum(const Cost* in, Cost* __restrict out, int width, int disparities, int window,
                      Cost* __restrict acc) {
    const int k = window / 2;
    auto at = [&](int u) { return in + static_cast<size_t>(std::clamp(u, 0, width - 1)) * disparities; };
    std::fill(acc, acc + disparities, Cost{0});
    for (int j = -k; j <= k; ++j) {
        const Cost* a = at(j);
        for (int d = 0; d < disparities; ++d) acc[d] = static_cast<Cost>(acc[d] + a[d]);
    }
    for (int u = 0; u < width; ++u) {
        std::copy(acc, acc + disparities, out + static_cast<size_t>(u) * disparities);
        const Cost* add = at(u + k + 1);
        const Cost* drop = at(u - k);
        for (int d = 0; d < disparities; ++d) acc[d] = static_cast<Cost>(acc[d] + add[d] - drop[d]);
    }
}

}  // namespace

SemiGlobalMatching::SemiGlobalMatching(const SemiGlobalOptions& options) : options_(options) {
    const auto odd = [](int n) { return n >= 1 && n % 2 == 1; };
    const int area = options.costWindow * options.costWindow;
    // Every sum must fit int16: a path's value stays under area x (cap + P2), four of them under
    // kPathSumLimit (then a penalty added to the sentinel fits too).
    if (options.numDisparities < 1 || options.numDisparities > 1024 || !odd(options.normaliseWindow) ||
        (options.normaliseWindow == 1 && !options.intensityTerm) ||
        !odd(options.costWindow) || !(options.costScale > 0) || options.costCap < 1 || options.p1 < 0 ||
        options.p2 < options.p1 || options.uniquenessRatio < 0 || options.uniquenessRatio >= 100 ||
        4 * area * (options.costCap + options.p2) >= kPathSumLimit)
        throw std::invalid_argument("SemiGlobalMatching: options out of range");
}

// One row of the per-pixel cost, [u][d]. Beyond the secondary's left edge its first column is
// repeated, as StereoSGBM's padding does (a cap there instead makes pixels that the secondary
// does not see choose a wrong disparity that is in range); selectRow refuses such matches.
STEREOISP_VECTOR_CLONES void SemiGlobalMatching::rowCost(const cv::Mat& left, const cv::Mat& right, int v, Cost* __restrict out) {
    const int width = left.cols, disparities = options_.numDisparities;
    const float* l = left.ptr<float>(v);
    const float* r = right.ptr<float>(v);
    std::vector<float>& leftLow = scratch_[0], &leftHigh = scratch_[1], &rightLow = scratch_[2],
                        &rightHigh = scratch_[3], &reversed = scratch_[4], &reversedLow = scratch_[5],
                        &reversedHigh = scratch_[6];
    halfPixelRange(l, width, leftLow.data(), leftHigh.data());
    halfPixelRange(r, width, rightLow.data(), rightHigh.data());
    // The secondary's row reversed, so that for one primary pixel the disparities read it forwards.
    for (int x = 0; x < width + disparities; ++x) {
        const int from = std::max(width - 1 - x, 0);
        reversed[x] = r[from];
        reversedLow[x] = rightLow[from];
        reversedHigh[x] = rightHigh[from];
    }
    const float cap = static_cast<float>(options_.costCap);
    for (int u = 0; u < width; ++u) {
        Cost* __restrict c = out + static_cast<size_t>(u) * disparities;
        const float* __restrict rv = reversed.data() + (width - 1 - u);
        const float* __restrict rLow = reversedLow.data() + (width - 1 - u);
        const float* __restrict rHigh = reversedHigh.data() + (width - 1 - u);
        const float value = l[u], low = leftLow[u], high = leftHigh[u];
        for (int d = 0; d < disparities; ++d) {
            const float forward = std::max(std::max(0.f, value - rHigh[d]), rLow[d] - value);
            const float backward = std::max(std::max(0.f, rv[d] - high), low - rv[d]);
            c[d] = static_cast<Cost>(std::min(std::min(forward, backward), cap) + 0.5f);
        }
    }
}

// The cost volume, each disparity's cost summed over costWindow x costWindow pixels (borders
// replicated), row by row so that only a window of rows is held before the sum.
void SemiGlobalMatching::computeCost(const cv::Mat& leftView, const cv::Mat& rightView) {
    const int width = leftView.cols, height = leftView.rows, disparities = options_.numDisparities;
    // In cost units; the inputs are left untouched.
    cv::Mat local[2], plain[2];
    if (options_.normaliseWindow > 1) {
        for (int i = 0; i < 2; ++i) {
            const cv::Mat& view = i == 0 ? leftView : rightView;
            cv::Mat mean;
            const cv::Size window(options_.normaliseWindow, options_.normaliseWindow);
            cv::blur(view, mean, window, {-1, -1}, cv::BORDER_REFLECT_101);
            cv::divide(view, cv::max(mean, kMeanFloor), local[i], options_.costScale);
        }
    }
    if (options_.intensityTerm) {
        // Over the columns the two views most likely share: the secondary sees the scene shifted
        // left by the disparity, half the range on average.
        const int shift = std::min(disparities / 2, width / 2);
        const double leftMean = cv::mean(leftView.colRange(shift, width))[0];
        const double rightMean = cv::mean(rightView.colRange(0, width - shift))[0];
        const double gain = options_.equaliseGain && rightMean > 0 && leftMean > 0 ? leftMean / rightMean : 1.0;
        leftView.convertTo(plain[0], CV_32F, options_.costScale);
        rightView.convertTo(plain[1], CV_32F, options_.costScale * gain);
    }
    for (std::vector<float>& row : scratch_) row.resize(width + disparities);
    secondTerm_.resize(static_cast<size_t>(width) * disparities);
    // With both terms each pixel and disparity takes the lower: the local means where a gain varies
    // across the views, the intensities where a local mean straddles a depth edge.
    auto pixelCost = [&](int row, Cost* out) {
        if (local[0].empty()) return rowCost(plain[0], plain[1], row, out);
        rowCost(local[0], local[1], row, out);
        if (plain[0].empty()) return;
        rowCost(plain[0], plain[1], row, secondTerm_.data());
        lowerOf(out, secondTerm_.data(), secondTerm_.size());
    };
    const size_t rowLength = static_cast<size_t>(width) * disparities;
    cost_.resize(rowLength * height);
    const int window = options_.costWindow, k = window / 2;
    if (window == 1) {
        for (int v = 0; v < height; ++v) pixelCost(v, cost_.data() + v * rowLength);
        return;
    }
    // Rows summed along the row, in a ring of window + 1 (the rows v - k .. v + k + 1, clamped).
    const int ringSize = window + 1;
    rowRing_.resize(rowLength * ringSize);
    rowRingHolds_.assign(ringSize, -1);
    std::vector<Cost> rawRow(rowLength), acc(disparities);
    auto summedRow = [&](int row) -> const Cost* {
        row = std::clamp(row, 0, height - 1);
        Cost* slot = rowRing_.data() + static_cast<size_t>(row % ringSize) * rowLength;
        if (rowRingHolds_[row % ringSize] != row) {
            pixelCost(row, rawRow.data());
            horizontalBoxSum(rawRow.data(), slot, width, disparities, window, acc.data());
            rowRingHolds_[row % ringSize] = row;
        }
        return slot;
    };
    std::vector<Cost> column(rowLength, 0);
    for (int j = -k; j <= k; ++j) {
        const Cost* r = summedRow(j);
        for (size_t i = 0; i < rowLength; ++i) column[i] = static_cast<Cost>(column[i] + r[i]);
    }
    for (int v = 0; v < height; ++v) {
        std::copy(column.begin(), column.end(), cost_.begin() + static_cast<std::ptrdiff_t>(v * rowLength));
        if (v + 1 == height) break;
        const Cost* add = summedRow(v + k + 1);
        const Cost* drop = summedRow(v - k);
        for (size_t i = 0; i < rowLength; ++i) column[i] = static_cast<Cost>(column[i] + add[i] - drop[i]);
    }
}

// Winner takes all on one row of the aggregated cost ([u][d]), then the uniqueness test, the
// sub-pixel fit and StereoSGBM's left-right check: each secondary pixel takes the disparity of
// the primary pixel that chose it at the lowest sum, and a primary pixel whose choice disagrees
// with that by more than disp12MaxDiff (at both roundings) is refused.
void SemiGlobalMatching::selectRow(const Cost* sum, int width, int16_t* out) {
    const int disparities = options_.numDisparities;
    secondaryLowest_.assign(width, kPathSumLimit);
    secondaryDisparity_.assign(width, -1);
    for (int u = 0; u < width; ++u) {
        const Cost* __restrict s = sum + static_cast<size_t>(u) * disparities;
        Cost lowest = kPathSumLimit;
        for (int d = 0; d < disparities; ++d) lowest = std::min(lowest, s[d]);
        int best = 0;
        while (s[best] != lowest) ++best;
        out[u] = -16;
        // The lowest sum away from the winner's neighbours, for the uniqueness test.
        Cost other = kPathSumLimit;
        for (int d = 0; d < best - 1; ++d) other = std::min(other, s[d]);
        for (int d = best + 2; d < disparities; ++d) other = std::min(other, s[d]);
        // Not unique, or a match beyond the secondary's left edge.
        if (other * (100 - options_.uniquenessRatio) < lowest * 100 || best > u) continue;
        if (lowest < secondaryLowest_[u - best]) {
            secondaryLowest_[u - best] = lowest;
            secondaryDisparity_[u - best] = static_cast<int16_t>(best);
        }
        int fixed = best * 16;
        if (best > 0 && best < disparities - 1) {
            const int below = s[best - 1], above = s[best + 1];
            const int curvature = std::max(below + above - 2 * lowest, 1);
            fixed += ((below - above) * 16 + curvature) / (2 * curvature);
        }
        out[u] = static_cast<int16_t>(std::max(fixed, 0));
    }
    const int tolerance = options_.disp12MaxDiff;
    auto disagrees = [&](int u, int d) {
        const int x = u - d;
        return x >= 0 && secondaryDisparity_[x] >= 0 && std::abs(secondaryDisparity_[x] - d) > tolerance;
    };
    for (int u = 0; u < width; ++u)
        if (out[u] >= 0 && disagrees(u, out[u] >> 4) && disagrees(u, (out[u] + 15) >> 4)) out[u] = -16;
}

STEREOISP_VECTOR_CLONES cv::Mat SemiGlobalMatching::compute(const cv::Mat& left, const cv::Mat& right) {
    if (left.type() != CV_32FC1 || right.type() != CV_32FC1 || left.size() != right.size())
        throw std::invalid_argument("SemiGlobalMatching: the views must be CV_32FC1 of one size");
    const int width = left.cols, height = left.rows, disparities = options_.numDisparities;
    cv::Mat disparity(left.size(), CV_16SC1, cv::Scalar(-16));
    if (left.empty()) return disparity;
    computeCost(left, right);
    const int area = options_.costWindow * options_.costWindow;
    const Cost p1 = static_cast<Cost>(options_.p1 * area), p2 = static_cast<Cost>(options_.p2 * area);
    const size_t rowLength = static_cast<size_t>(width) * disparities;
    // Down and right: the first half of the sums, kept. Up and left: the rest, added one row at a
    // time, and each row's disparities chosen while its sums are in the cache.
    sum_.resize(cost_.size());
    aggregateSweep(
        cost_.data(), width, height, disparities, +1, p1, p2,
        [&](int v, int u, const Cost* h, const Cost* vertical) {
            Cost* __restrict s = sum_.data() + v * rowLength + static_cast<size_t>(u) * disparities;
            for (int d = 0; d < disparities; ++d) s[d] = static_cast<Cost>(h[d] + vertical[d]);
        },
        [](int) {});
    rowSum_.resize(rowLength);
    aggregateSweep(
        cost_.data(), width, height, disparities, -1, p1, p2,
        [&](int v, int u, const Cost* h, const Cost* vertical) {
            const Cost* __restrict first = sum_.data() + v * rowLength + static_cast<size_t>(u) * disparities;
            Cost* __restrict s = rowSum_.data() + static_cast<size_t>(u) * disparities;
            for (int d = 0; d < disparities; ++d) s[d] = static_cast<Cost>(first[d] + h[d] + vertical[d]);
        },
        [&](int v) { selectRow(rowSum_.data(), width, disparity.ptr<int16_t>(v)); });
    if (options_.speckleWindow > 0)
        cv::filterSpeckles(disparity, -16, options_.speckleWindow, 16 * options_.speckleRange);
    return disparity;
}

}  // namespace stereoisp
