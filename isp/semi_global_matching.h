#pragma once
// Semi-global matching (Hirschmüller 2008) on float images, with a cost that does not amplify
// the noise: the matcher's own engine, where OpenCV's StereoSGBM matches the x-Sobel of an
// 8-bit image, which doubles the noise the pre-filter leaves (NOTES.md, session 27).

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

namespace stereoisp {

// The cost of matching primary pixel x with secondary pixel x - d is the lower of two
// Birchfield-Tomasi (sampling-insensitive) absolute differences: of the two views each divided by
// its normaliseWindow x normaliseWindow mean, so that a gain between the views that varies across
// them (vignetting, a lens's shading seen at two positions, two sensors' responses) is not a
// mismatch, and of their intensities, the secondary scaled to the primary's mean (equaliseGain),
// which is not biased where a local mean straddles a depth edge. Summed over costWindow x
// costWindow pixels, then aggregated along four paths (left, right, up, down) (NOTES.md, session 27).
struct SemiGlobalOptions {
    int numDisparities = 64;   // searched: 0 .. numDisparities - 1
    int normaliseWindow = 15;  // odd; 1: no local-mean term
    bool intensityTerm = true;  // the intensities' term (at least one of the two)
    bool equaliseGain = true;   // the intensities' term: the secondary scaled to the primary's mean
    float costScale = 714.f;   // cost units per unit of intensity (or of the ratio to the local mean)
    int costCap = 128;         // truncation of one pixel's cost (occlusions, specularities)
    int costWindow = 5;        // odd
    int p1 = 16, p2 = 80;      // smoothness penalties per pixel of the cost window
    int uniquenessRatio = 5;   // percent, as StereoSGBM's
    int disp12MaxDiff = 1;     // left-right consistency
    int speckleWindow = 100, speckleRange = 2;  // cv::filterSpeckles, as StereoSGBM's
};

// Thread rules: one object is used by one thread at a time; it keeps its cost volumes (two
// bytes per pixel and disparity, twice) between calls so that a stream allocates them once.
class SemiGlobalMatching {
public:
    // Throws std::invalid_argument for options out of range.
    explicit SemiGlobalMatching(const SemiGlobalOptions& options);

    // `left`, `right`: CV_32FC1 of one size, non-negative. Returns CV_16SC1 as StereoSGBM does:
    // 16 x disparity, -16 where invalid (no unique match, a failed left-right check, a speckle,
    // or a match outside the secondary view). Throws std::invalid_argument for other types or sizes.
    cv::Mat compute(const cv::Mat& left, const cv::Mat& right);

private:
    void rowCost(const cv::Mat& left, const cv::Mat& right, int v, int16_t* out);
    void computeCost(const cv::Mat& left, const cv::Mat& right);
    void selectRow(const int16_t* sum, int width, int16_t* out);

    SemiGlobalOptions options_;
    // Working memory, kept between calls.
    std::vector<int16_t> cost_;     // [v][u][d], summed over the cost window
    std::vector<int16_t> sum_;      // the first two paths' sum, [v][u][d]
    std::vector<int16_t> rowSum_;   // one row of all four paths' sum, [u][d]
    std::vector<int16_t> rowRing_;  // rows of cost summed along the row, for the window's column sum
    std::vector<int> rowRingHolds_;
    std::vector<int16_t> secondaryLowest_, secondaryDisparity_;  // one row
    std::vector<int16_t> secondTerm_;                            // one row of cost, [u][d]
    std::vector<float> scratch_[7];
};

}  // namespace stereoisp
