#include "isp/nonlocal_means.h"

#include <algorithm>
#include <stdexcept>
#include <vector>

#include "isp/vector_clones.h"

namespace stereoisp {

namespace {

// exp(x) for x <= 0 as (1 + x / 1024)^1024: within 0.05 % at x = -1 and 2.3 % at the cut-off
// (x = -6.9), and the loops around it vectorise, which they do not with std::exp.
inline float patchWeight(float x) {
    float v = std::max(1.f + x * (1.f / 1024.f), 0.f);
    v *= v, v *= v, v *= v, v *= v, v *= v;  // ^32
    v *= v, v *= v, v *= v, v *= v, v *= v;  // ^1024
    return v;
}

constexpr float kCutoff = 0.001f;

// One row of one offset: the patch distances from the column sums, their weights, and the
// base end of each pair accumulated. A patch radius known at compile time (Radius >= 0) lets
// the patch sum unroll and the loop vectorise; Radius < 0 reads `radius` instead.
template <int Radius>
STEREOISP_VECTOR_CLONES void accumulateRow(int radius, const float* __restrict columns, const float* __restrict b, float scale,
                   float* __restrict sumP, float* __restrict weightP, float* __restrict weights, int x0, int x1) {
    const int t = Radius >= 0 ? Radius : radius;
    for (int x = x0; x < x1; ++x) {
        float distance = 0.f;
        for (int k = -t; k <= t; ++k) distance += columns[x + k];
        float weight = patchWeight(distance * scale);
        weight = weight < kCutoff ? 0.f : weight;
        weights[x] = weight;
        sumP[x] += weight * b[x];
        weightP[x] += weight;
    }
}

using AccumulateRow = void (*)(int, const float*, const float*, float, float*, float*, float*, int, int);

AccumulateRow accumulateRowFor(int radius) {
    switch (radius) {
        case 1: return accumulateRow<1>;
        case 2: return accumulateRow<2>;
        case 3: return accumulateRow<3>;
        default: return accumulateRow<-1>;
    }
}

}  // namespace

STEREOISP_VECTOR_CLONES cv::Mat nonLocalMeans(const cv::Mat& image, float h, const NonLocalMeansOptions& options) {
    if (image.type() != CV_32FC1) throw std::invalid_argument("nonLocalMeans: the image must be CV_32FC1");
    if (options.patch < 1 || options.patch % 2 == 0 || options.search < 1 || options.search % 2 == 0 ||
        options.stride < 1)
        throw std::invalid_argument("nonLocalMeans: patch and search sizes must be odd and positive, the stride positive");
    if (!(h > 0) || image.empty()) return image.clone();

    const int t = options.patch / 2, r = options.search / 2, pad = t + r;
    cv::Mat padded;
    cv::copyMakeBorder(image, padded, pad, pad, pad, pad, cv::BORDER_REFLECT_101);
    cv::Mat sum = cv::Mat::zeros(padded.size(), CV_32FC1);
    cv::Mat weightSum = cv::Mat::zeros(padded.size(), CV_32FC1);
    const float scale = -1.f / (static_cast<float>(options.patch * options.patch) * h * h);
    const int width = padded.cols;
    // ring: the squared differences of the patch rows the column sums hold, to take them out again
    std::vector<float> ring(static_cast<size_t>(options.patch) * width), columns(width), weights(width);
    const AccumulateRow accumulate = accumulateRowFor(t);

    // Each offset of one half of the search window, (dx, dy) with dy > 0 or dy = 0 < dx, on the
    // stride's grid: the weight of the pair (p, p + o) serves p and p + o alike.
    for (int dy = 0; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx) {
            if ((dy == 0 && dx <= 0) || dx % options.stride != 0 || dy % options.stride != 0) continue;
            // Base samples p whose pair touches the output; their patches stay inside `padded`.
            const int y0 = pad - dy, y1 = pad + image.rows;
            const int x0 = pad - std::max(dx, 0), x1 = pad + image.cols - std::min(dx, 0);
            const int c0 = x0 - t, c1 = x1 + t;  // the columns the patch sums read
            // Adds the squared differences of row y to the column sums, taking out those of the
            // row the ring slot held (zeros at the start).
            auto slide = [&](int y) {
                const float* __restrict a = padded.ptr<float>(y);
                const float* __restrict b = padded.ptr<float>(y + dy) + dx;
                float* __restrict slot = ring.data() + static_cast<size_t>(y % options.patch) * width;
                float* __restrict col = columns.data();
                for (int x = c0; x < c1; ++x) {
                    const float d = a[x] - b[x];
                    col[x] += d * d - slot[x];
                    slot[x] = d * d;
                }
            };
            std::fill(columns.begin(), columns.end(), 0.f);
            std::fill(ring.begin(), ring.end(), 0.f);
            for (int y = y0 - t; y < y0 + t; ++y) slide(y);
            for (int y = y0; y < y1; ++y) {
                slide(y + t);
                const float* a = padded.ptr<float>(y);
                const float* b = padded.ptr<float>(y + dy) + dx;
                accumulate(t, columns.data(), b, scale, sum.ptr<float>(y), weightSum.ptr<float>(y), weights.data(), x0, x1);
                // A separate loop: with dy = 0 both ends of a pair lie on one row.
                const float* __restrict w = weights.data();
                float* __restrict sumQ = sum.ptr<float>(y + dy) + dx;
                float* __restrict weightQ = weightSum.ptr<float>(y + dy) + dx;
                for (int x = x0; x < x1; ++x) {
                    sumQ[x] += w[x] * a[x];
                    weightQ[x] += w[x];
                }
            }
        }

    const cv::Rect inner(pad, pad, image.cols, image.rows);
    cv::Mat out;
    cv::divide(sum(inner) + image, weightSum(inner) + 1.0, out);  // each sample's own weight is 1
    return out;
}

}  // namespace stereoisp
