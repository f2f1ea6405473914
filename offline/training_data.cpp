#include "offline/training_data.h"

#include <cmath>
#include <cstdio>
#include <optional>

#include <opencv2/imgproc.hpp>

#include "isp/demosaic.h"
#include "isp/fusion.h"
#include "isp/mosaic.h"
#include "isp/restorer.h"
#include "isp/stereo_matcher.h"
#include "isp/warp.h"
#include "offline/synthesis.h"

namespace stereoisp {
namespace {

const BayerFormat kRggb(BayerFormat::Order::RGGB, 16);

double uniform(std::mt19937_64& rng, double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); }
int uniformInt(std::mt19937_64& rng, int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng); }

}  // namespace

TrainingSampler::TrainingSampler(std::vector<cv::Mat> images, int patch) : images_(std::move(images)), patch_(patch) {
    CV_Assert(!images_.empty() && patch % 2 == 0);
}

void TrainingSampler::setStereoPairs(std::vector<TrainingStereoPair> pairs) {
    pairs_.clear();
    pairRanges_.clear();
    for (auto& pair : pairs) {
        double largest = 0;
        cv::Mat known = pair.disparity == pair.disparity;  // not NaN
        cv::minMaxLoc(pair.disparity, nullptr, &largest, nullptr, nullptr, known);
        const int range = 2 * static_cast<int>(std::ceil(std::min(largest, 192.0) / 2.0)) + 2;
        if (pair.left.cols < patch_ + range + 2 || pair.left.rows < patch_ + 2) continue;
        pairRanges_.push_back(range);
        pairs_.push_back(std::move(pair));
    }
}

void TrainingSampler::setSingleViewMix(const SingleViewMix& mix) {
    CV_Assert(mix.cleanShare >= 0 && mix.cleanShare <= 1);
    CV_Assert(mix.partialViewShare >= 0 && mix.partialViewShare <= 1);
    CV_Assert(mix.hardShare >= 0 && mix.hardShare <= 1);
    mix_ = mix;
}

namespace {
// Of the noisy patches, this share photon (shot) noise, the rest Gaussian.
constexpr double kPhotonShareOfNoisy = 0.75;

// "12.5 %": a share for the model card.
std::string percent(double share) {
    char text[32];
    std::snprintf(text, sizeof text, "%g %%", std::round(share * 1000) / 10);
    return text;
}
}  // namespace

NoiseCondition TrainingSampler::randomCondition(std::mt19937_64& rng) const {
    const double pick = uniform(rng, 0, 1), noisy = 1.0 - mix_.cleanShare;
    if (pick < kPhotonShareOfNoisy * noisy) return NoiseCondition::photons(std::exp(uniform(rng, std::log(6.0), std::log(1000.0))));
    if (pick < noisy) return NoiseCondition::gaussian(uniform(rng, 1.0, 20.0));
    return NoiseCondition::clean();
}

std::string TrainingSampler::describeNoise() const {
    const double noisy = 1.0 - mix_.cleanShare;
    return "noise P6-P1000 (log-uniform) " + percent(kPhotonShareOfNoisy * noisy) + ", G1-G20 " +
           percent((1.0 - kPhotonShareOfNoisy) * noisy) +
           ", clean " + percent(mix_.cleanShare);
}

cv::Mat TrainingSampler::randomCrop(std::mt19937_64& rng, int width, int height) const {
    for (;;) {
        const cv::Mat& image = images_[static_cast<std::size_t>(uniformInt(rng, 0, static_cast<int>(images_.size()) - 1))];
        if (image.cols < width || image.rows < height) continue;
        const int x = uniformInt(rng, 0, image.cols - width), y = uniformInt(rng, 0, image.rows - height);
        cv::Mat crop = image(cv::Rect(x, y, width, height)).clone();
        const int flip = uniformInt(rng, -1, 2);  // -1, 0, 1 flip; 2 none
        if (flip < 2) cv::flip(crop, crop, flip);
        return crop;
    }
}

ViewWeights averagingWeights(double views) {
    CV_Assert(views >= 1.0 && views <= 3.0);
    if (views < 2.0) {
        // (1 - w) n1 + w n2: variance 1 - 2w + 2w^2 = 1 / views.
        const double w = (1.0 - std::sqrt(std::max(0.0, 2.0 / views - 1.0))) / 2.0;
        return {1.0 - w, w, 0.0};
    }
    // a n1 + a n2 + b n3, 2a + b = 1: variance 2a^2 + b^2 = 1 / views.
    const double b = (1.0 - std::sqrt(std::max(0.0, 6.0 / views - 2.0))) / 3.0, a = (1.0 - b) / 2.0;
    return {a, a, b};
}

namespace {
constexpr int kHardCandidates = 4;

// Mean squared error of bilinear demosaicking the crop's RGGB mosaic, away from the border.
double bilinearError(const cv::Mat& rgb) {
    const cv::Mat restored = demosaicBilinear(mosaicFromRgb(rgb, kRggb), kRggb);
    const cv::Rect inner(2, 2, rgb.cols - 4, rgb.rows - 4);
    cv::Mat diff = restored(inner) - rgb(inner);
    const cv::Scalar squared = cv::mean(diff.mul(diff));
    return squared[0] + squared[1] + squared[2];
}
}  // namespace

cv::Mat TrainingSampler::hardestCrop(std::mt19937_64& rng, cv::Mat first) const {
    double largest = bilinearError(first);
    for (int i = 1; i < kHardCandidates; ++i) {
        cv::Mat crop = randomCrop(rng, patch_, patch_);
        const double error = bilinearError(crop);
        if (error > largest) {
            largest = error;
            first = std::move(crop);
        }
    }
    return first;
}

cv::Mat TrainingSampler::averagedViews(const cv::Mat& clean, cv::Mat& noisy, const NoiseParams& noise,
                                       std::mt19937_64& rng) const {
    // The fusion reports 2 to 2.67 views where it accepts the warped view (it is interpolated,
    // so less noisy than one sample), 1 to 2 where the view barely agrees and gets a part share:
    // mostly close to 2 (on the train split 64-76 % of those between 1.75 and 2, NOTES.md
    // session 25), so 2 - u^3 for u uniform (63 %).
    const bool partial = mix_.partialViewShare > 0 && uniform(rng, 0, 1) < mix_.partialViewShare;
    const double v = partial ? 2.0 - std::pow(uniform(rng, 0, 1), 3.0) : uniform(rng, 2.0, 2.67);
    const ViewWeights weights = averagingWeights(v);
    cv::Mat second = clean.clone(), third = clean.clone();
    addNoise(second, noise, rng);
    addNoise(third, noise, rng);
    cv::Mat views(clean.size(), CV_32FC1, cv::Scalar(1.f));
    for (int r = uniformInt(rng, 1, 3); r > 0; --r) {
        const int w = uniformInt(rng, patch_ / 4, patch_), h = uniformInt(rng, patch_ / 4, patch_);
        const int x = uniformInt(rng, 0, patch_ - w), y = uniformInt(rng, 0, patch_ - h);
        views(cv::Rect(x, y, w, h)).setTo(static_cast<float>(v));
    }
    cv::Mat averaged = noisy * weights.first + second * weights.second + third * weights.third;
    averaged.copyTo(noisy, views > 1.0f);
    return views;
}

std::string TrainingSampler::describeCrops() const {
    if (mix_.hardShare <= 0) return "random crop and flip";
    return "random crop and flip; of the clean patches " + percent(mix_.hardShare) + " the hardest of " +
           std::to_string(kHardCandidates) + " crops by bilinear demosaicking's error";
}

std::string TrainingSampler::describeViews() const {
    if (mix_.partialViewShare <= 0) return "2-2.67 averaged views";
    return "averaged views, " + percent(mix_.partialViewShare) +
           " of them 1-2 (a part share, 2 - u^3 for u uniform) and the rest 2-2.67";
}

NetworkInput TrainingSampler::noisyInput(const cv::Mat& clean, const NoiseParams& noise, double fusedShare,
                                         std::mt19937_64& rng) const {
    cv::Mat noisy = clean.clone();
    addNoise(noisy, noise, rng);
    if (uniform(rng, 0, 1) < fusedShare && !noise.isClean()) {
        const cv::Mat views = averagedViews(clean, noisy, noise, rng);
        return singleViewInput(noisy, noise, &views);
    }
    return singleViewInput(noisy, noise);
}

TrainingSample TrainingSampler::single(std::mt19937_64& rng, double fusedShare) const {
    TrainingSample sample;
    sample.target = randomCrop(rng, patch_, patch_);
    // The photon level is relative to the whole image's mean, as in PROTOCOL; patches are
    // parts of images of mean brightness around 0.4.
    const NoiseParams noise = randomCondition(rng).paramsFor(uniform(rng, 0.25, 0.55));
    if (noise.isClean() && mix_.hardShare > 0 && uniform(rng, 0, 1) < mix_.hardShare)
        sample.target = hardestCrop(rng, std::move(sample.target));
    const cv::Mat clean = mosaicFromRgb(sample.target, kRggb);
    sample.input = noisyInput(clean, noise, fusedShare, rng);
    return sample;
}

NoiseParams TrainingSampler::randomLinearNoise(std::mt19937_64& rng, double meanSignal) {
    const double pick = uniform(rng, 0, 1);
    if (pick < 0.4) {
        // Brooks et al.'s shot / read pair (PROTOCOL section 6 LREAD), shot range widened
        // to 2e-2 for the darkest scenes.
        const double logShot = uniform(rng, std::log(1e-4), std::log(2e-2));
        const double logRead = 2.18 * logShot + 1.20 + std::normal_distribution<double>(0.0, 0.26)(rng);
        return {std::exp(logShot), std::exp(logRead)};
    }
    if (pick < 0.8) {
        // LP<alpha> relative to a whole image's mean, of which the patch mean is a sample.
        const double photons = std::exp(uniform(rng, std::log(3.0), std::log(1000.0)));
        return NoiseCondition::photons(photons).paramsFor(meanSignal * uniform(rng, 0.6, 1.6));
    }
    return {};
}

std::string TrainingSampler::describeLinearNoise() {
    return "linear raw unprocessed from the sRGB photos (Brooks et al.: random XYZ-to-camera mix of 4 matrices, "
           "gains, highlight-preserving inverse tone and gamma, PROTOCOL section 6); noise: shot/read pairs "
           "(log shot 1e-4..2e-2, read from it as LREAD) 40 %, LP3-LP1000 (log-uniform, relative to 0.6-1.6x the "
           "patch mean) 40 %, clean 20 %";
}

TrainingSample TrainingSampler::linearRaw(std::mt19937_64& rng, double fusedShare) const {
    const LinearRawMetadata metadata = drawLinearRawMetadata(rng);
    TrainingSample sample;
    sample.target = unprocessToLinear(randomCrop(rng, patch_, patch_), metadata);
    const cv::Mat clean = mosaicFromRgb(sample.target, kRggb);
    const NoiseParams noise = randomLinearNoise(rng, cv::mean(clean)[0]);
    sample.input = noisyInput(clean, noise, fusedShare, rng);
    return sample;
}

StereoPatch TrainingSampler::layeredScene(std::mt19937_64& rng, int maxObjects) const {
    const int p = patch_;
    const int maxDisparity = 32;
    // Scene coordinates X: the left view is columns [margin, margin + p) of every layer; the
    // right view's pixel xr sees scene point X with X - d(X) = xr + margin.
    const int margin = maxDisparity;
    const int canvasWidth = p + 2 * margin;
    struct Layer {
        cv::Mat texture;  // p x canvasWidth
        cv::Mat mask;     // CV_8UC1
        double d0 = 0, gx = 0, gy = 0;  // disparity d = d0 + gx * X + gy * y
        double disparity(double X, int y) const { return d0 + gx * X + gy * y; }
        // The scene point seen by right-canvas column Xr: solve X - d(X) = Xr.
        double sourceOf(double Xr, int y) const { return (Xr + d0 + gy * y) / (1.0 - gx); }
    };
    std::vector<Layer> layers;
    Layer background{randomCrop(rng, canvasWidth, p), cv::Mat(p, canvasWidth, CV_8UC1, cv::Scalar(255))};
    background.gx = uniform(rng, -0.04, 0.04);
    background.gy = uniform(rng, -0.06, 0.06);
    background.d0 = uniform(rng, 0, 12) + std::max(0.0, -background.gx * canvasWidth) + std::max(0.0, -background.gy * p);
    layers.push_back(background);
    double front = background.d0 + std::max(0.0, background.gx) * canvasWidth + std::max(0.0, background.gy) * p;
    for (int objects = uniformInt(rng, 0, maxObjects); objects > 0 && front < maxDisparity - 3; --objects) {
        Layer layer{randomCrop(rng, canvasWidth, p), cv::Mat::zeros(p, canvasWidth, CV_8UC1)};
        layer.d0 = front = std::min(maxDisparity - 1.0, front + uniform(rng, 2, 8));
        const cv::Point centre(margin + uniformInt(rng, 0, p), uniformInt(rng, 0, p));
        const cv::Size axes(uniformInt(rng, 4, p / 2), uniformInt(rng, 4, p / 2));
        cv::ellipse(layer.mask, centre, axes, uniform(rng, 0, 180), 0, 360, cv::Scalar(255), cv::FILLED);
        layers.push_back(layer);
    }
    auto sample = [&](const Layer& layer, int y, double X) {
        const double clamped = std::clamp(X, 0.0, canvasWidth - 1.0);
        const int x0 = static_cast<int>(clamped);
        const int x1 = std::min(canvasWidth - 1, x0 + 1);
        const float t = static_cast<float>(clamped - x0);
        return layer.texture.at<cv::Vec3f>(y, x0) * (1 - t) + layer.texture.at<cv::Vec3f>(y, x1) * t;
    };
    auto covers = [&](const Layer& layer, int y, double X) {
        const int xi = static_cast<int>(std::lround(X));
        return xi >= 0 && xi < canvasWidth && layer.mask.at<uint8_t>(y, xi);
    };

    StereoPatch out;
    out.left = cv::Mat(p, p, CV_32FC3);
    out.right = cv::Mat(p, p, CV_32FC3);
    out.disparity = cv::Mat(p, p, CV_32FC1);
    out.visible = cv::Mat(p, p, CV_8UC1);
    cv::Mat leftLayer(p, p, CV_32SC1), rightLayer(p, p, CV_32SC1);
    for (int y = 0; y < p; ++y)
        for (int x = 0; x < p; ++x) {
            const double X = x + margin;
            int l = static_cast<int>(layers.size()) - 1;
            while (l > 0 && !covers(layers[l], y, X)) --l;
            out.left.at<cv::Vec3f>(y, x) = sample(layers[l], y, X);
            out.disparity.at<float>(y, x) = static_cast<float>(layers[l].disparity(X, y));
            leftLayer.at<int>(y, x) = l;

            int r = static_cast<int>(layers.size()) - 1;
            while (r > 0 && !covers(layers[r], y, layers[r].sourceOf(x + margin, y))) --r;
            out.right.at<cv::Vec3f>(y, x) = sample(layers[r], y, layers[r].sourceOf(x + margin, y));
            rightLayer.at<int>(y, x) = r;
        }
    for (int y = 0; y < p; ++y)
        for (int x = 0; x < p; ++x) {
            const int xr = static_cast<int>(std::lround(x - out.disparity.at<float>(y, x)));
            out.visible.at<uint8_t>(y, x) = xr >= 0 && rightLayer.at<int>(y, xr) == leftLayer.at<int>(y, x) ? 255 : 0;
        }
    return out;
}

TrainingSampler::WarpedScene TrainingSampler::warpedScene(std::mt19937_64& rng, const NoiseParams& noise) const {
    const StereoPatch scene = layeredScene(rng);
    WarpedScene out;
    out.target = scene.left;
    out.primary = mosaicFromRgb(scene.left, kRggb);
    cv::Mat secondary = mosaicFromRgb(scene.right, kRggb);
    addNoise(out.primary, noise, rng);
    addNoise(secondary, noise, rng);
    Disparity disparity = disparityFromTruth(scene.disparity);
    disparity.valid &= scene.visible;
    out.warped = warpToPrimary(secondary, disparity, kRggb);
    return out;
}

TrainingSample TrainingSampler::fusedStereo(std::mt19937_64& rng) const {
    const NoiseParams noise = randomCondition(rng).paramsFor(uniform(rng, 0.25, 0.55));
    const WarpedScene scene = warpedScene(rng, noise);
    const FusedMosaic fused = fuseViews(scene.primary, scene.warped, kRggb, noise);
    return {singleViewInput(fused.mosaic, noise, &fused.views), scene.target};
}

namespace {

// The disparity the daemon's default matcher estimates on a noisy raw pair.
Disparity matchedDisparity(const cv::Mat& primary, const cv::Mat& secondary, const NoiseParams& noise, float range) {
    SgbmOptions sgbm;
    sgbm.maxDisparity = range;
    return makeStereoMatcher("sgbm-raw", sgbm)->match({primary, secondary, kRggb, noise});
}

// A smooth random field in [-1, 1]: a 4x4 grid of uniform values, bicubically enlarged.
cv::Mat smoothField(std::mt19937_64& rng, cv::Size size) {
    cv::Mat grid(4, 4, CV_32FC1), field;
    for (int i = 0; i < 16; ++i) grid.at<float>(i) = static_cast<float>(uniform(rng, -1, 1));
    cv::resize(grid, field, size, 0, 0, cv::INTER_CUBIC);
    return cv::max(cv::min(field, 1.0), -1.0);
}

// A specular highlight: a white Gaussian blob added to `view`.
void addHighlight(std::mt19937_64& rng, cv::Mat& view) {
    const double sigma = uniform(rng, 3, 16), amplitude = uniform(rng, 0.1, 0.6);
    const double cx = uniform(rng, 0, view.cols), cy = uniform(rng, 0, view.rows);
    for (int y = 0; y < view.rows; ++y)
        for (int x = 0; x < view.cols; ++x) {
            const double r2 = ((x - cx) * (x - cx) + (y - cy) * (y - cy)) / (2 * sigma * sigma);
            const float add = static_cast<float>(amplitude * std::exp(-r2));
            view.at<cv::Vec3f>(y, x) += cv::Vec3f(add, add, add);
        }
}

// The views of a learned-fusion sample in the network's domain: the paper's sRGB mosaic as
// they are, with a section 1 condition; or unprocessed into one random camera's linear raw
// (both views alike, as one rig's two sensors), with sensor noise for the primary's level.
// The sRGB draws come first, in the order samples drew them before the linear domain existed.
class ViewDomain {
public:
    ViewDomain(const TrainingSampler& sampler, std::mt19937_64& rng, bool linearRaw) {
        if (linearRaw)
            metadata_ = drawLinearRawMetadata(rng);
        else
            srgbNoise_ = sampler.randomCondition(rng).paramsFor(uniform(rng, 0.25, 0.55));
    }
    cv::Mat views(const cv::Mat& srgb) const { return metadata_ ? unprocessToLinear(srgb, *metadata_) : srgb; }
    NoiseParams noise(std::mt19937_64& rng, const cv::Mat& cleanPrimary) const {
        return metadata_ ? TrainingSampler::randomLinearNoise(rng, cv::mean(cleanPrimary)[0]) : srgbNoise_;
    }

private:
    std::optional<LinearRawMetadata> metadata_;
    NoiseParams srgbNoise_;
};

}  // namespace

std::string TrainingSampler::describeLearnedFusion() {
    return "with real pairs set, half of the samples crops of them (wide enough on the left for every match), "
           "matched by sgbm-raw on the noisy raw views; the rest half layered synthetic stereo scenes (up to three objects) with the disparity estimated by sgbm-raw on "
           "the noisy raw views, half a photo crop on a planar disparity field warped by its true disparity; in half "
           "of all the right view lit differently (per-channel gain exp(N(0, 0.08)) times 1 + up to 0.2 of a smooth "
           "random field), in a fifth a highlight in one view only; warped and fused as the daemon does";
}

// A crop of a real pair: both views `range` columns wider on the left than the patch, so that
// every patch pixel can find its match; matched, warped and fused on the wide crop as the
// daemon does on a frame, then the patch cut out (even offsets keep the CFA phase).
TrainingSample TrainingSampler::realPairSample(std::mt19937_64& rng, bool linearRaw) const {
    const std::size_t index = static_cast<std::size_t>(uniformInt(rng, 0, static_cast<int>(pairs_.size()) - 1));
    const TrainingStereoPair& pair = pairs_[index];
    const int range = pairRanges_[index], p = patch_, width = p + range;
    const int x0 = 2 * uniformInt(rng, 0, (pair.left.cols - width) / 2), y0 = 2 * uniformInt(rng, 0, (pair.left.rows - p) / 2);
    const cv::Rect wide(x0, y0, width, p);
    ViewDomain domain(*this, rng, linearRaw);
    const cv::Mat left = domain.views(pair.left(wide).clone()), right = domain.views(pair.right(wide).clone());
    cv::Mat primary = mosaicFromRgb(left, kRggb), secondary = mosaicFromRgb(right, kRggb);
    const NoiseParams noise = domain.noise(rng, primary);
    addNoise(primary, noise, rng);
    addNoise(secondary, noise, rng);
    const Disparity disparity = matchedDisparity(primary, secondary, noise, static_cast<float>(range));
    const WarpedView warped = warpToPrimary(secondary, disparity, kRggb);
    const FusedPlanes fused = fuseViewPlanes(primary, warped, kRggb, noise);
    const cv::Rect cut(range, 0, p, p), planeCut(range / 2, 0, p / 2, p / 2);
    BayerPlanes mosaic, views;
    for (std::size_t i = 0; i < mosaic.size(); ++i) {
        mosaic[i] = fused.mosaic[i](planeCut).clone();
        views[i] = fused.views[i](planeCut).clone();
    }
    return {fusedStereoInput(mosaic, views, warped.mosaic(cut).clone(), warped.valid(cut).clone(), noise),
            left(cut).clone()};
}

TrainingSample TrainingSampler::learnedFusion(std::mt19937_64& rng, bool linearRaw) const {
    if (!pairs_.empty() && uniform(rng, 0, 1) < 0.5) return realPairSample(rng, linearRaw);
    ViewDomain domain(*this, rng, linearRaw);
    const bool estimated = uniform(rng, 0, 1) < 0.5;
    StereoPatch scene = layeredScene(rng, estimated ? 3 : 0);
    if (uniform(rng, 0, 1) < 0.5) {
        std::normal_distribution<double> logGain(0, 0.08);
        const cv::Scalar gain(std::exp(logGain(rng)), std::exp(logGain(rng)), std::exp(logGain(rng)));
        cv::Mat field = 1.0 + uniform(rng, 0, 0.2) * smoothField(rng, scene.right.size());
        cv::Mat field3;
        cv::merge(std::vector<cv::Mat>{field, field, field}, field3);
        scene.right = scene.right.mul(field3);
        cv::multiply(scene.right, gain, scene.right);
    }
    if (uniform(rng, 0, 1) < 0.2) addHighlight(rng, uniform(rng, 0, 1) < 0.5 ? scene.left : scene.right);
    for (cv::Mat* view : {&scene.left, &scene.right}) *view = domain.views(cv::min(cv::max(*view, 0.0), 1.0));
    cv::Mat primary = mosaicFromRgb(scene.left, kRggb), secondary = mosaicFromRgb(scene.right, kRggb);
    const NoiseParams noise = domain.noise(rng, primary);
    addNoise(primary, noise, rng);
    addNoise(secondary, noise, rng);
    Disparity disparity;
    if (estimated) {
        disparity = matchedDisparity(primary, secondary, noise, 32);  // layeredScene's range
    } else {
        disparity = disparityFromTruth(scene.disparity);
        disparity.valid &= scene.visible;
    }
    const WarpedView warped = warpToPrimary(secondary, disparity, kRggb);
    const FusedPlanes fused = fuseViewPlanes(primary, warped, kRggb, noise);
    return {fusedStereoInput(fused.mosaic, fused.views, warped.mosaic, warped.valid, noise), scene.left};
}

TrainingSample TrainingSampler::stereo(std::mt19937_64& rng, int stage, bool validityPlane) const {
    const NoiseParams noise = randomCondition(rng).paramsFor(uniform(rng, 0.25, 0.55));
    if (stage == 1) {
        TrainingSample sample;
        sample.target = randomCrop(rng, patch_, patch_);
        const cv::Mat clean = mosaicFromRgb(sample.target, kRggb);
        cv::Mat primary = clean.clone(), secondary = clean.clone();
        addNoise(primary, noise, rng);
        addNoise(secondary, noise, rng);
        const cv::Mat valid(clean.size(), CV_8UC1, cv::Scalar(255));
        sample.input = stereoViewInput(primary, secondary, valid, noise, validityPlane);
        return sample;
    }
    const WarpedScene scene = warpedScene(rng, noise);
    return {stereoViewInput(scene.primary, scene.warped.mosaic, scene.warped.valid, noise, validityPlane), scene.target};
}

}  // namespace stereoisp
