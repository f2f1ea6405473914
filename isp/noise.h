#pragma once
// Poisson-Gaussian sensor noise (PROTOCOL.md section 1): variance(x) = a * x + b on the
// normalised signal. Conditions name a photon level or a Gaussian sigma.

#include <cstdint>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/sensor_area.h"

namespace stereoisp {

struct NoiseParams {
    double a = 0.0;  // signal-dependent (shot noise) gain, 1 / photons-per-unit-signal
    double b = 0.0;  // signal-independent variance (read noise)
    double variance(double x) const { return a * (x > 0 ? x : 0) + b; }
    bool isClean() const { return a == 0.0 && b == 0.0; }
};

// The noise of a mode that bins or scales its crop down to frameSize, from the noise at full
// resolution: each sample averages binX x binY pixels, so the variance falls by their number (as
// libcamera's Raspberry Pi IPA takes a mode's noise factor, sqrt(binX binY)).
NoiseParams noiseOfMode(const NoiseParams& fullResolution, const SensorArea& area, const cv::Size& frameSize);

// A second camera's noise once the reference camera's moved from `referenceThen` to
// `referenceNow` (a gain or exposure change the rig makes to both alike): each part keeps its
// ratio to the reference's part; a part the reference did not have then is kept as it was.
NoiseParams noiseFollowing(const NoiseParams& other, const NoiseParams& referenceThen, const NoiseParams& referenceNow);

// A sensor's noise across its analogue gain g (a multiplier): shot noise's variance grows with
// g, read noise has a part before the gain stage, amplified with the signal, and a part after
// it, which is not: a(g) = shotPerGain g, b(g) = readBeforeGain g^2 + readAfterGain. Measured
// at one gain, the model cannot split the read noise (readAfterGain 0: all of it scales);
// `stereoisp noise` on captures at several gains fits both parts.
struct GainNoiseModel {
    double shotPerGain = 0;
    double readBeforeGain = 0;
    double readAfterGain = 0;
    NoiseParams at(double gain) const { return {shotPerGain * gain, readBeforeGain * gain * gain + readAfterGain}; }
    // From a model measured at `gain` whose read-noise variance after the gain stage is
    // `readAfterGain` (at most measured.b).
    static GainNoiseModel fromMeasurement(const NoiseParams& measured, double gain, double readAfterGain = 0);
};

// The model from fits at two or more gains (gain, a, b): a(g) through the origin, b(g) on g^2
// and 1, by least squares weighted alike; both parts kept >= 0. Throws std::invalid_argument
// for fewer than two distinct gains or a gain that is not positive.
struct GainNoiseFit {
    GainNoiseModel model;
    double rmsShot = 0, rmsRead = 0;  // residuals of a and b, relative to their mean
};
GainNoiseFit fitGainNoiseModel(const std::vector<std::pair<double, NoiseParams>>& perGain);

// "P10": 10 photons per pixel on average, shot noise only. "G10": Gaussian with
// sigma = 10/255. "clean": no noise.
class NoiseCondition {
public:
    static std::optional<NoiseCondition> parse(const std::string& text);
    static NoiseCondition clean() { return NoiseCondition(); }
    static NoiseCondition photons(double alpha);
    static NoiseCondition gaussian(double sigma255);

    const std::string& name() const { return name_; }
    // Twice the light: P10 -> P20, G10 -> G(10/sqrt 2). PROTOCOL's `oracle` row.
    NoiseCondition doubledPhotons() const;
    // Parameters for a clean mosaic whose mean is `meanSignal` (photon level is a mean).
    NoiseParams paramsFor(double meanSignal) const;

private:
    std::string name_ = "clean";
    double photons_ = 0.0;  // alpha, 0 = no shot noise
    double sigma_ = 0.0;    // Gaussian sigma on [0, 1]
};

// The noise model of a sensor from frames of a static scene (normalised mosaics, CV_32FC1,
// one size, at least 2): each pixel's mean and variance over the frames, averaged in 64
// brightness bins, then variance = a * mean + b fitted by least squares weighted by the
// pixels per bin (a and b kept >= 0), on the bins clear of black and white clipping. This is how to calibrate a camera for the daemon:
// record a still, textured or flat scene at the gain and exposure it will run with.
// Throws std::invalid_argument for fewer than 2 frames or mismatched sizes.
struct NoiseFit {
    NoiseParams params;
    int bins = 0;      // brightness bins that held enough pixels
    double rms = 0.0;  // root mean square of the fit's residual variance, weighted like the fit
};
NoiseFit fitNoiseModel(const std::vector<cv::Mat>& frames);

// The same model from one frame (a raw still): the two green samples of each 2x2 block see
// nearly the same light, so their difference is mostly noise; its robust spread per
// brightness level (its lower quartile, which texture disturbs least) gives the variance.
// Texture finer than the block still raises the estimate somewhat.
NoiseFit estimateNoiseFromGreens(const cv::Mat& normalisedMosaic, const BayerFormat& format);

// Adds noise in place to a CV_32FC1 mosaic; no clipping (negative values stay).
void addNoise(cv::Mat& mosaic, const NoiseParams& params, std::mt19937_64& rng);

}  // namespace stereoisp
