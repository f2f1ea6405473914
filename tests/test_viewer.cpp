// `stereoisp view` end to end, in a real browser: the daemon on the sample recording, the
// viewer subscribed to it, Debian's headless Chromium (through chromedriver) on the page. The
// screenshot's image region must be the published frame (PSNR against the frame `sub`
// received), the fps plot must have points, and a daemon restart must be recovered from.
#include <gtest/gtest.h>

#include <netinet/in.h>
#include <sys/socket.h>

#include <opencv2/imgcodecs.hpp>

#include "clients/viewer.h"
#include "offline/metrics.h"
#include "process.h"
#include "temp_dir.h"
#include "webdriver.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;
using namespace std::chrono_literals;

namespace {

const std::string kDaemon = STEREOISPD_PATH;
const std::string kTool = STEREOISP_PATH;
const std::string kSample = STEREOISP_SAMPLE_RECORDING;

int freePort() {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address);
    socklen_t size = sizeof address;
    ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &size);
    ::close(fd);
    return ntohs(address.sin_port);
}

std::vector<double> numbers(const std::string& json) {
    std::vector<double> out;
    std::regex number("-?[0-9]+(\\.[0-9]+)?([eE][-+]?[0-9]+)?");
    for (auto it = std::sregex_iterator(json.begin(), json.end(), number); it != std::sregex_iterator(); ++it)
        out.push_back(std::stod(it->str()));
    return out;
}

std::string waitForLine(const std::filesystem::path& file, const std::string& prefix, std::chrono::seconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
        std::ifstream in(file);
        std::string line;
        while (std::getline(in, line))
            if (line.rfind(prefix, 0) == 0) return line;
        std::this_thread::sleep_for(50ms);
    }
    return "";
}

}  // namespace

// The camera line: what a camera engineer tuning a rig watches (the light, the white balance,
// the exposure loop), from the frame's colour and the stats' auto exposure.
TEST(Viewer, TheCameraLineShowsTheColourAndExposureUsed) {
    EXPECT_EQ(cameraSummary(nullptr, nullptr), "");
    v1::ColourInfo srgb;  // the paper's sRGB mosaics: no sensor colour
    EXPECT_EQ(cameraSummary(&srgb, nullptr), "");
    v1::ColourInfo linear;
    linear.set_domain("linear");
    for (double g : {1.8, 1.0, 1.55}) linear.add_white_balance(g);
    linear.set_estimated(true);
    linear.set_colour_temperature_k(2856.4);
    linear.set_lens_shading(true);
    v1::AutoExposure exposure;
    exposure.set_exposure(20000);
    exposure.set_exposure_in_us(true);
    exposure.set_gain(4.736);
    exposure.set_level(0.1512);
    exposure.set_target_level(0.15);
    exposure.set_converged(true);
    EXPECT_EQ(cameraSummary(&linear, &exposure),
              "exposure 20000 us x 4.74 gain, level 0.151 / 0.150 (converged) | 2856 K, white balance 1.80 1.00 1.55 "
              "(estimated), lens shading corrected");
    linear.set_transfer("linear");
    EXPECT_NE(cameraSummary(&linear, nullptr).find("lens shading corrected, linear RGB (shown as is: dark)"), std::string::npos);
    linear.set_secondary_lens_shading(true);
    EXPECT_NE(cameraSummary(&linear, nullptr).find("lens shading corrected (both lenses), linear RGB"), std::string::npos);
    exposure.set_exposure_in_us(false);
    exposure.set_converged(false);
    EXPECT_EQ(cameraSummary(nullptr, &exposure), "exposure 20000 (driver units) x 4.74 gain, level 0.151 / 0.150 (adjusting)");
}

// The noise line: the model the restorer used, and the secondary's where the fusion weighed the
// views by each camera's own (a noisier unit).
TEST(Viewer, TheNoiseLineShowsEachCamerasModelUsed) {
    v1::FrameInfo info;
    EXPECT_EQ(noiseSummary(info), "") << "no model: the paper's synthetic noise or an unmeasured camera";
    info.mutable_noise()->set_a(0.0012);
    info.mutable_noise()->set_b(1.1e-5);
    EXPECT_EQ(noiseSummary(info), "noise 0.0012 x + 1.1e-05");
    info.mutable_secondary_noise()->set_a(0.0048);
    info.mutable_secondary_noise()->set_b(4.4e-5);
    EXPECT_EQ(noiseSummary(info), "noise 0.0012 x + 1.1e-05, the secondary's 0.0048 x + 4.4e-05 (views weighed by it)");
}

TEST(Viewer, ShowsTheLiveStreamInABrowserAndSurvivesADaemonRestart) {
    ASSERT_TRUE(std::filesystem::exists("/usr/bin/chromium") && std::filesystem::exists("/usr/bin/chromedriver"))
        << "Debian's chromium and chromium-driver are needed (scripts/setup.sh installs them)";
    TempDir dir;
    const std::string endpoint = "ipc://" + (dir / "frames.ipc").string();
    const std::vector<std::string> daemonArgs{kDaemon, "--source", "replay:" + kSample, "--rate", "10", "--loop",
                                              "--publish", endpoint, "--restorer", "fused-bilinear", "--threads", "1",
                                              "--stats-interval", "200", "--publish-single"};
    auto daemon = std::make_unique<ChildProcess>(daemonArgs, dir / "daemon1");
    ChildProcess sub({kTool, "sub", endpoint, "--out", (dir / "sub").string(), "--timeout", "120"}, dir / "sub");
    ChildProcess view({kTool, "view", endpoint, "--http", "127.0.0.1:0"}, dir / "view");
    const std::string announced = waitForLine(dir / "view.out", "view: http://", 30s);
    ASSERT_FALSE(announced.empty()) << "the viewer did not say where it serves";
    const std::string url = announced.substr(6, announced.find(' ', 6) - 6);

    Browser browser(dir / "chromedriver", freePort(), 1200, 900);
    browser.open(url);
    ASSERT_TRUE(browser.waitUntil("const v = window.stereoispView; return !!v && v.streaming && v.frames > 5;", 60s))
        << "the page never showed the stream";
    ASSERT_TRUE(browser.waitUntil("return (window.stereoispView.plotted || 0) >= 3;", 30s)) << "the fps plot has no points";
    EXPECT_EQ(browser.run("return document.getElementById('state').textContent;"), "\"live\"");
    EXPECT_EQ(browser.run("return document.getElementById('splitfigure').style.display;"), "\"\"")
        << "with --publish-single the split view shows";

    // Hold the images still, then compare what is on screen with what was published.
    browser.run("window.stereoispView.paused = true; return true;");
    ASSERT_TRUE(browser.waitUntil(
        "const i = document.getElementById('rgb'); return i.complete && i.naturalWidth === 346 && i.naturalHeight === 276;", 10s));
    std::this_thread::sleep_for(300ms);
    const uint64_t sequence = static_cast<uint64_t>(std::stoull(browser.run("return window.stereoispView.seq;")));
    const std::vector<double> rect =
        numbers(browser.run("const r = document.getElementById('rgb').getBoundingClientRect(); return [r.left, r.top];"));
    const std::vector<double> plotRect =
        numbers(browser.run("const r = document.getElementById('fps').getBoundingClientRect(); return [r.left, r.top, r.width, r.height];"));
    ASSERT_EQ(rect.size(), 2u);
    ASSERT_EQ(plotRect.size(), 4u);
    const cv::Mat shot = browser.screenshot();
    ASSERT_FALSE(shot.empty());
    const cv::Rect imageArea(static_cast<int>(std::lround(rect[0])), static_cast<int>(std::lround(rect[1])), 346, 276);
    ASSERT_TRUE((imageArea & cv::Rect(0, 0, shot.cols, shot.rows)) == imageArea) << "the image is off screen";
    const cv::Mat onScreen = shot(imageArea).clone();
    char name[64];
    std::snprintf(name, sizeof name, "rgb_%06llu.png", static_cast<unsigned long long>(sequence));
    const std::filesystem::path published = dir / "sub" / name;
    for (int i = 0; i < 100 && !std::filesystem::exists(published); ++i) std::this_thread::sleep_for(100ms);
    const cv::Mat reference = cv::imread(published.string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(reference.empty()) << "sub did not receive pair " << sequence;
    cv::Scalar mean, deviation;
    cv::meanStdDev(onScreen, mean, deviation);
    EXPECT_GT(deviation[0] + deviation[1] + deviation[2], 30) << "the image region is blank";
    const double match = psnr8(onScreen, reference);
    std::printf("  viewer: pair %llu on screen vs as published: %.1f dB\n", static_cast<unsigned long long>(sequence), match);
    // Another pair of the recording (same scene, other noise) scores about 28 dB here.
    EXPECT_GT(match, 40.0) << "what the page shows is not the published frame";
    // The fps line is drawn (its blue, #1565c0, in BGR).
    const cv::Rect plotArea(static_cast<int>(plotRect[0]), static_cast<int>(plotRect[1]), static_cast<int>(plotRect[2]),
                            static_cast<int>(plotRect[3]));
    cv::Mat line;
    cv::inRange(shot(plotArea & cv::Rect(0, 0, shot.cols, shot.rows)), cv::Scalar(150, 70, 0), cv::Scalar(230, 130, 60), line);
    EXPECT_GT(cv::countNonZero(line), 50) << "no fps line in the plot";
    browser.run("window.stereoispView.paused = false; return true;");

    // The daemon goes away: "no stream"; it comes back on the same endpoint: live again.
    daemon->signal(SIGTERM);
    EXPECT_EQ(daemon->wait(60s).status, 0);
    ASSERT_TRUE(browser.waitUntil(
        "return !window.stereoispView.streaming && document.getElementById('state').textContent === 'no stream';", 20s))
        << "the page did not notice the stream stopped";
    const long before = std::stol(browser.run("return window.stereoispView.frames;"));
    daemon = std::make_unique<ChildProcess>(daemonArgs, dir / "daemon2");
    EXPECT_TRUE(browser.waitUntil(
        "return window.stereoispView.streaming && window.stereoispView.frames > " + std::to_string(before + 3) + ";", 60s))
        << "the viewer did not recover from the restart";
    view.signal(SIGTERM);
    EXPECT_EQ(view.wait(30s).status, 0);
    sub.signal(SIGTERM);
}
