#pragma once
// Training samples for the learned restorers, synthesised on the fly (PROTOCOL.md section 1
// noise model): natural photos cropped to patches, mosaicked, noised at a random condition;
// for stereo, layered scenes with known disparity rendered with correct occlusions.

#include <random>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "isp/network_input.h"
#include "isp/noise.h"
#include "isp/warp.h"

namespace stereoisp {

struct TrainingSample {
    NetworkInput input;
    cv::Mat target;  // CV_32FC3 RGB, patch x patch
};

// A rendered stereo patch: left and right views and the left view's disparity.
struct StereoPatch {
    cv::Mat left, right;   // CV_32FC3 RGB
    cv::Mat disparity;     // CV_32FC1, full resolution
    cv::Mat visible;       // CV_8UC1, 255 where the left pixel is visible in the right view
};

// A real rectified pair of the train split: its right view differs from the left as a second
// camera's does (lighting, reflections, sensor), which synthesis does not reproduce.
struct TrainingStereoPair {
    cv::Mat left, right;  // CV_32FC3 RGB in [0, 1]
    cv::Mat disparity;    // CV_32FC1, left view, NaN where unknown
};

// The noise mix of the sRGB-mosaic samples (randomCondition): the share of clean patches, the
// rest noisy (3:1 photon to Gaussian noise). More clean patches buy good-light demosaicking for
// a little denoising (NOTES.md, session 12).
struct SingleViewMix {
    double cleanShare = 0.2;
    // Of the patches with averaged views, the share whose views lie between 1 and 2 rather than
    // 2 and 2.67: the fusion's soft verdict gives a warped sample that barely agrees a part
    // share (NOTES.md, session 25). 0 draws exactly as the networks before it were trained.
    double partialViewShare = 0;
    // The share of clean patches picked as the hardest to demosaic of a few crops (the largest
    // error of bilinear demosaicking), as Gharbi et al. mined hard patches; noisy patches are not
    // mined (mined noisy ones cost denoising, NOTES.md session 25). 0 draws as before.
    double hardShare = 0;
};

// Weights of three independent noise draws of one clean mosaic whose sum has the noise of
// `views` views averaged (first^2 + second^2 + third^2 = 1 / views, the weights summing to 1),
// for 1 <= views <= 3: below 2 the second draw takes a part share and the third none.
struct ViewWeights {
    double first, second, third;
};
ViewWeights averagingWeights(double views);

class TrainingSampler {
public:
    // `images`: CV_32FC3 RGB in [0, 1], each at least patch + 64 pixels wide and patch tall.
    TrainingSampler(std::vector<cv::Mat> images, int patch);
    // Real pairs for learnedFusion (each wider than patch + its largest disparity).
    void setStereoPairs(std::vector<TrainingStereoPair> pairs);
    void setSingleViewMix(const SingleViewMix& mix);

    // Noise drawn as describeNoise() says; with probability `fusedShare` parts of the patch
    // carry the noise of several views averaged (describeViews()), with a noise plane that
    // says so, as a fused stereo mosaic does.
    TrainingSample single(std::mt19937_64& rng, double fusedShare = 0.5) const;

    // Linear raw (PROTOCOL section 6): the photo unprocessed into a random camera's linear
    // raw, mosaicked, noised with sensor noise (shot/read or photons); target the clean linear
    // camera RGB (not white balanced). Views averaged as in single().
    TrainingSample linearRaw(std::mt19937_64& rng, double fusedShare = 0.5) const;
    static NoiseParams randomLinearNoise(std::mt19937_64& rng, double meanSignal);
    static std::string describeLinearNoise();
    // The averaged views and the crops of single() and linearRaw(), for the model card.
    std::string describeViews() const;
    std::string describeCrops() const;

    // Stereo DemosaicNet: stage 1 feeds the primary twice with independent noise, stage 2 a
    // synthetic right view warped by its ground-truth disparity.
    TrainingSample stereo(std::mt19937_64& rng, int stage, bool validityPlane) const;

    // The fused restorer's real input: a layered scene, the right view warped by its
    // ground-truth disparity and fused into the left (fuseViews), with the views map that
    // fusion reports; target the clean left view.
    TrainingSample fusedStereo(std::mt19937_64& rng) const;

    // The learned stereo restorer's input (network_input.h fusedStereoInput) as the daemon
    // builds it, on a layered scene whose views may be lit differently (a gain field on the
    // right view, a highlight in one view only): half of the samples with objects in front and
    // the disparity estimated by the daemon's default matcher on the noisy raw views (so the
    // warped view is wrong in places), half a plain photo crop on a planar disparity field,
    // warped by its true disparity (so natural images stay the bulk of what it restores).
    // With real pairs set, half of the samples are crops of them instead, matched by the same
    // matcher. Target the clean left view. `linearRaw`: both views unprocessed into one random
    // camera's linear raw with sensor noise, as linearRaw() does (target linear camera RGB).
    TrainingSample learnedFusion(std::mt19937_64& rng, bool linearRaw = false) const;
    static std::string describeLearnedFusion();  // for model cards

    // A background with a planar disparity field and up to `maxObjects` textured ellipses in
    // front of it (their number drawn from 0 to maxObjects).
    StereoPatch layeredScene(std::mt19937_64& rng, int maxObjects = 3) const;
    NoiseCondition randomCondition(std::mt19937_64& rng) const;
    std::string describeNoise() const;  // the mix randomCondition and single() draw, for model cards
    int patch() const { return patch_; }

private:
    // A layered scene with noisy views, the right one warped by the ground truth.
    struct WarpedScene {
        cv::Mat target, primary;
        WarpedView warped;
    };
    WarpedScene warpedScene(std::mt19937_64& rng, const NoiseParams& noise) const;
    // The network input of `clean` with `noise` drawn, with averaged views in part of it
    // with probability `fusedShare` (single() and linearRaw() alike).
    NetworkInput noisyInput(const cv::Mat& clean, const NoiseParams& noise, double fusedShare,
                            std::mt19937_64& rng) const;
    // Replaces rectangles of `noisy` by the average of 1-2.67 views (describeViews()); returns the views map.
    cv::Mat averagedViews(const cv::Mat& clean, cv::Mat& noisy, const NoiseParams& noise, std::mt19937_64& rng) const;
    cv::Mat randomCrop(std::mt19937_64& rng, int width, int height) const;
    // The hardest to demosaic of `first` and kHardCandidates - 1 more random crops.
    cv::Mat hardestCrop(std::mt19937_64& rng, cv::Mat first) const;
    TrainingSample realPairSample(std::mt19937_64& rng, bool linearRaw) const;
    std::vector<cv::Mat> images_;
    int patch_;
    SingleViewMix mix_;
    std::vector<TrainingStereoPair> pairs_;
    std::vector<int> pairRanges_;  // search range per pair: its largest disparity, even
};

}  // namespace stereoisp
