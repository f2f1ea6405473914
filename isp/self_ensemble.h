#pragma once
// Geometric self-ensemble: a restorer run on up to eight transposed and flipped copies of its
// input (the dihedral group of the square), each result mapped back and averaged. A network's
// errors differ between orientations more than its signal does, so the mean is closer to the
// truth, for n times the compute (Lim et al. 2017's "+" models). A Bayer mosaic stays a Bayer
// mosaic under these maps; only its 2x2 order changes, and every restorer takes every order.

#include <memory>

#include "isp/bayer_format.h"
#include "isp/restorer.h"

namespace stereoisp {

// One of the eight maps: transpose first (or not), then flip (cv::flip's code: 1 about the
// vertical axis, 0 about the horizontal one, -1 both; kNoFlip none).
struct SquareSymmetry {
    static constexpr int kNoFlip = 2;
    bool transpose = false;
    int flip = kNoFlip;
};

// The order of the mosaic `format` describes after `symmetry` maps a `size` image.
BayerFormat transformedFormat(const BayerFormat& format, SquareSymmetry symmetry, cv::Size size);
// The image under the map, and back.
cv::Mat applySymmetry(const cv::Mat& image, SquareSymmetry symmetry);
cv::Mat undoSymmetry(const cv::Mat& image, SquareSymmetry symmetry);

// The first `transforms` maps (1, 2, 4 or 8: identity; then the transpose, the half turn and
// the anti-transpose; then the four flips) around `inner`, which keeps its thread rules.
// Throws std::invalid_argument for another count.
std::unique_ptr<Restorer> makeSelfEnsembleRestorer(std::unique_ptr<Restorer> inner, int transforms);

}  // namespace stereoisp
