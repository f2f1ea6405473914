#include "isp/stereo_rig.h"

#include <cmath>
#include <stdexcept>

#include <opencv2/calib3d.hpp>

namespace stereoisp {
namespace {

template <int M, int N>
bool finite(const cv::Matx<double, M, N>& m) {
    for (int i = 0; i < M * N; ++i)
        if (!std::isfinite(m.val[i])) return false;
    return true;
}

void validateCamera(const CameraGeometry& camera, const std::string& name) {
    if (!finite(camera.K) || !finite(camera.R) || !finite(camera.P))
        throw std::invalid_argument(name + " camera: a matrix holds a non-finite value");
    for (double d : camera.distortion)
        if (!std::isfinite(d)) throw std::invalid_argument(name + " camera: a distortion coefficient is not finite");
    if (camera.K(0, 0) <= 0 || camera.K(1, 1) <= 0 || camera.K(2, 2) != 1 || camera.K(1, 0) != 0 || camera.K(2, 0) != 0 ||
        camera.K(2, 1) != 0)
        throw std::invalid_argument(name + " camera: camera matrix is not [fx s cx; 0 fy cy; 0 0 1] with fx, fy > 0");
    if (std::abs(cv::determinant(camera.R) - 1) > 1e-3 || cv::norm(camera.R * camera.R.t() - cv::Matx33d::eye()) > 1e-3)
        throw std::invalid_argument(name + " camera: rectification matrix is not a rotation");
    if (camera.P(0, 0) <= 0 || camera.P(1, 1) <= 0 || camera.P(2, 2) != 1)
        throw std::invalid_argument(name + " camera: projection matrix is not [f 0 cx Tx; 0 f cy 0; 0 0 1 0]");
    const std::size_t n = camera.distortion.size();
    if (camera.distortionModel == "plumb_bob") {
        if (n != 4 && n != 5)
            throw std::invalid_argument(name + " camera: plumb_bob takes 5 distortion coefficients, got " + std::to_string(n));
    } else if (camera.distortionModel == "rational_polynomial") {
        if (n != 8)
            throw std::invalid_argument(name + " camera: rational_polynomial takes 8 distortion coefficients, got " +
                                        std::to_string(n));
    } else {
        throw std::invalid_argument(name + " camera: unknown distortion model '" + camera.distortionModel +
                                    "' (plumb_bob or rational_polynomial)");
    }
}

}  // namespace

double StereoRig::baseline() const { return -secondary.P(0, 3) / secondary.P(0, 0); }

void validateRig(const StereoRig& rig) {
    if (rig.imageSize.width <= 0 || rig.imageSize.height <= 0) throw std::invalid_argument("image size is zero");
    validateCamera(rig.primary, "primary");
    validateCamera(rig.secondary, "secondary");
    if (!(std::abs(rig.baseline()) > 0)) throw std::invalid_argument("baseline is zero (secondary projection has no Tx)");
    // Horizontal epipolar lines: the rectified rows must coincide.
    if (std::abs(rig.primary.P(1, 1) - rig.secondary.P(1, 1)) > 1e-6 ||
        std::abs(rig.primary.P(1, 2) - rig.secondary.P(1, 2)) > 1e-6 || std::abs(rig.secondary.P(1, 3)) > 1e-9)
        throw std::invalid_argument("projection matrices are not rectified horizontally (fy, cy or Ty differ)");
    if (rig.R && (!finite(*rig.R) || std::abs(cv::determinant(*rig.R) - 1) > 1e-3))
        throw std::invalid_argument("relative rotation R is not a rotation");
    if (rig.T && !finite(cv::Matx<double, 3, 1>(rig.T->val)))
        throw std::invalid_argument("relative translation T holds a non-finite value");
}

StereoRig rigFromStereoCalibration(const cv::Size& size, const cv::Matx33d& K1, const std::vector<double>& D1,
                                   const cv::Matx33d& K2, const std::vector<double>& D2, const cv::Matx33d& R,
                                   const cv::Vec3d& T) {
    StereoRig rig;
    rig.imageSize = size;
    rig.primary.K = K1;
    rig.secondary.K = K2;
    rig.primary.distortion = D1;
    rig.secondary.distortion = D2;
    rig.primary.distortionModel = D1.size() == 8 ? "rational_polynomial" : "plumb_bob";
    rig.secondary.distortionModel = D2.size() == 8 ? "rational_polynomial" : "plumb_bob";
    rig.R = R;
    rig.T = T;
    validateCamera({K1, D1, rig.primary.distortionModel, cv::Matx33d::eye(), cv::Matx34d(1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0)},
                   "primary");
    validateCamera({K2, D2, rig.secondary.distortionModel, cv::Matx33d::eye(), cv::Matx34d(1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0)},
                   "secondary");
    if (cv::norm(T) == 0) throw std::invalid_argument("baseline is zero (T = 0)");
    cv::Mat R1, R2, P1, P2, Q;
    cv::stereoRectify(cv::Mat(K1), D1, cv::Mat(K2), D2, size, cv::Mat(R), cv::Mat(T), R1, R2, P1, P2, Q,
                      cv::CALIB_ZERO_DISPARITY, 0);
    rig.primary.R = cv::Matx33d(R1);
    rig.secondary.R = cv::Matx33d(R2);
    rig.primary.P = cv::Matx34d(P1);
    rig.secondary.P = cv::Matx34d(P2);
    validateRig(rig);
    return rig;
}

StereoRig realisticRig(const RealisticRigOptions& o) {
    // Each camera turned by about half the relative rotation, about all three axes.
    const cv::Vec3d axisPrimary(0.4, -0.6, 0.3), axisSecondary(-0.5, 0.7, -0.9);
    cv::Mat Rp, Rs, relative;
    auto turn = [&](double scale) {
        cv::Rodrigues(axisPrimary * (scale * CV_PI / 180), Rp);
        cv::Rodrigues(axisSecondary * (scale * CV_PI / 180), Rs);
        cv::Rodrigues(cv::Mat(Rs.t() * Rp), relative);
        return cv::norm(relative) * 180 / CV_PI;
    };
    const double unit = turn(1.0);
    turn(unit > 0 ? o.rotationDeg / unit : 0);  // nearly linear at these angles
    StereoRig rig;
    rig.imageSize = o.size;
    const double f = o.focal, df = o.focalDifference;
    const double cx = (o.size.width - 1) / 2.0, cy = (o.size.height - 1) / 2.0;
    rig.primary.K = cv::Matx33d(f * (1 + df / 2), 0, cx + 2.5, 0, f * (1 + df / 2), cy - 1.5, 0, 0, 1);
    rig.secondary.K = cv::Matx33d(f * (1 - df / 2), 0, cx - 3.0, 0, f * (1 - df / 2), cy + 2.0, 0, 0, 1);
    rig.primary.distortion = {o.k1, -o.k1 / 4, 0.0005, -0.0003, 0};
    rig.secondary.distortion = {0.9 * o.k1, -0.9 * o.k1 / 4, -0.0002, 0.0004, 0};
    rig.primary.R = cv::Matx33d(Rp);
    rig.secondary.R = cv::Matx33d(Rs);
    const cv::Matx34d P(f, 0, cx + o.margin, 0, 0, f, cy + o.margin, 0, 0, 0, 1, 0);
    rig.primary.P = P;
    rig.secondary.P = P;
    rig.secondary.P(0, 3) = -f * o.baseline;
    // x2 = R x1 + T: native 1 -> rectified -> shifted by the baseline -> native 2.
    rig.R = rig.secondary.R.t() * rig.primary.R;
    rig.T = rig.secondary.R.t() * cv::Vec3d(-o.baseline, 0, 0);
    validateRig(rig);
    return rig;
}

StereoRig rectifiedRig(const cv::Size& size, double focal, double baseline, double cx, double cy) {
    StereoRig rig;
    rig.imageSize = size;
    const cv::Matx33d K(focal, 0, cx, 0, focal, cy, 0, 0, 1);
    rig.primary.K = rig.secondary.K = K;
    rig.primary.distortion = rig.secondary.distortion = std::vector<double>(5, 0.0);
    rig.primary.P = cv::Matx34d(focal, 0, cx, 0, 0, focal, cy, 0, 0, 0, 1, 0);
    rig.secondary.P = cv::Matx34d(focal, 0, cx, -focal * baseline, 0, focal, cy, 0, 0, 0, 1, 0);
    rig.R = cv::Matx33d::eye();
    rig.T = cv::Vec3d(-baseline, 0, 0);
    return rig;
}

}  // namespace stereoisp
