#pragma once
// Geometric self-ensemble: a restorer run on up to eight transposed and flipped copies of its
// input (the dihedral group of the square), each result mapped back and averaged. A network's
// errors differ between orientations more than its signal does, so the mean is closer to the
// truth, for n times the compute (Lim et al. 2017's "+" models). A Bayer mosaic stays a Bayer
// mosaic under these maps; only its 2x2 order changes, and every restorer takes every order.

#include <array>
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

// The eight maps in the ensemble's order: identity; then the transpose, the half turn (both
// flips) and the anti-transpose; then the four flips. The first 2 and the first 4 are subgroups.
inline constexpr std::array<SquareSymmetry, 8> kSquareSymmetries{{{false, SquareSymmetry::kNoFlip},
                                                                  {true, SquareSymmetry::kNoFlip},
                                                                  {false, -1},
                                                                  {true, -1},
                                                                  {false, 1},
                                                                  {false, 0},
                                                                  {true, 1},
                                                                  {true, 0}}};

// Whether `transforms` is an ensemble size: 1, 2, 4 or 8 (the command lines check with it).
constexpr bool isSelfEnsembleSize(int transforms) {
    return transforms == 1 || transforms == 2 || transforms == 4 || transforms == 8;
}

// The order of the mosaic `format` describes after `symmetry` maps a `size` image.
BayerFormat transformedFormat(const BayerFormat& format, SquareSymmetry symmetry, cv::Size size);
// The image under the map, and back.
cv::Mat applySymmetry(const cv::Mat& image, SquareSymmetry symmetry);
cv::Mat undoSymmetry(const cv::Mat& image, SquareSymmetry symmetry);

// The first `transforms` of kSquareSymmetries around `inner`, which keeps its thread rules;
// with 1, `inner` itself. Throws std::invalid_argument for a count that isSelfEnsembleSize refuses.
std::unique_ptr<Restorer> makeSelfEnsembleRestorer(std::unique_ptr<Restorer> inner, int transforms);

}  // namespace stereoisp
