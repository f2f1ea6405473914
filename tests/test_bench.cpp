// `stereoisp bench` as a user runs it: the figures it prints are also in its JSON, for every
// pipeline and size asked, and the peer pipelines are told apart by their own names.
#include <fstream>
#include <regex>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "process.h"
#include "recording_fixture.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;
using namespace std::chrono_literals;

namespace {
const std::string kTool = STEREOISP_PATH;
const std::string kScene = std::string(STEREOISP_DATA_DIR) + "/stereo/middlebury2014q/ArtL";
}  // namespace

TEST(Bench, MeasuresEveryPipelineAndSizeInOneRun) {
    TempDir dir;
    const ProcessResult r = runProcess({kTool, "bench", "--scene", kScene, "--sizes", "160x128,192x96", "--pipelines",
                                        "fused-bilinear,classic", "--frames", "12", "--paced-fps", "60", "--json",
                                        (dir / "b.json").string(), "--plot", (dir / "b.png").string()},
                                       dir / "bench", 300s);
    ASSERT_EQ(r.status, 0) << r.err;
    std::ifstream in(dir / "b.json");
    const std::string json((std::istreambuf_iterator<char>(in)), {});
    for (const char* key : {"\"machine\"", "\"convolution_peak_gmacs\"", "\"fps\"", "\"psnr_db\"", "\"latency_ms\"",
                            "\"stage_p50_ms\"", "\"paced\""})
        EXPECT_NE(json.find(key), std::string::npos) << key;
    // Four runs (two pipelines at two sizes), each with a positive rate and a sane PSNR.
    const std::regex run("\"pipeline\": \"(fused-bilinear|classic)\"[^\\n]*\"size\": \"(160x128|192x96)\", \"fps\": "
                         "([0-9.e+]+), \"psnr_db\": ([0-9.e+]+)");
    int runs = 0;
    for (auto it = std::sregex_iterator(json.begin(), json.end(), run); it != std::sregex_iterator(); ++it) {
        ++runs;
        EXPECT_GT(std::stod((*it)[3]), 0.0);
        EXPECT_GT(std::stod((*it)[4]), 15.0);
        EXPECT_LT(std::stod((*it)[4]), 45.0);
    }
    EXPECT_EQ(runs, 4);
    EXPECT_FALSE(cv::imread((dir / "b.png").string()).empty());
    EXPECT_NE(r.out.find("convolution peak"), std::string::npos);
    const ProcessResult bad = runProcess({kTool, "bench", "--scene", kScene, "--pipelines", "fused-magic"}, dir / "bad");
    EXPECT_EQ(bad.status, 2);
    EXPECT_NE(bad.err.find("unknown restorer"), std::string::npos) << bad.err;
}
