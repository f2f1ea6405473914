#include <gtest/gtest.h>

#include "isp/bayer_format.h"

using namespace stereoisp;

TEST(BayerFormat, ParsesAndPrintsNames) {
    auto format = BayerFormat::fromString("GRBG10P");
    ASSERT_TRUE(format);
    EXPECT_EQ(format->order(), BayerFormat::Order::GRBG);
    EXPECT_EQ(format->bitDepth(), 10u);
    EXPECT_EQ(format->packing(), BayerFormat::Packing::CSI2);
    EXPECT_EQ(format->toString(), "GRBG10P");
    EXPECT_EQ(BayerFormat::fromString("bggr")->toString(), "BGGR16");
    EXPECT_EQ(BayerFormat::fromString("RGGB12")->bitDepth(), 12u);
}

TEST(BayerFormat, RejectsUnknownOrImpossibleFormats) {
    EXPECT_FALSE(BayerFormat::fromString("RGBG"));
    EXPECT_FALSE(BayerFormat::fromString("RGGB14P"));  // CSI-2 packing is defined for 10 and 12 bits here
    EXPECT_FALSE(BayerFormat::fromString("RGGB4"));
    EXPECT_FALSE(BayerFormat::fromString("RGGBx"));
    EXPECT_FALSE(BayerFormat::orderFromString("XYZW"));
}

TEST(BayerFormat, ColoursFollowTheOrder) {
    const BayerFormat rggb(BayerFormat::Order::RGGB, 12);
    EXPECT_EQ(rggb.colourAt(0, 0), CfaColour::Red);
    EXPECT_EQ(rggb.colourAt(1, 0), CfaColour::Green);
    EXPECT_EQ(rggb.colourAt(0, 1), CfaColour::Green);
    EXPECT_EQ(rggb.colourAt(1, 1), CfaColour::Blue);
    EXPECT_EQ(rggb.colourAt(3, 5), CfaColour::Blue);
    const BayerFormat gbrg(BayerFormat::Order::GBRG, 12);
    EXPECT_EQ(gbrg.colourAt(1, 0), CfaColour::Blue);
    EXPECT_EQ(gbrg.colourAt(0, 1), CfaColour::Red);
}

TEST(BayerFormat, PlaneOffsetsLandOnTheirColourForEveryOrder) {
    for (auto order : {BayerFormat::Order::RGGB, BayerFormat::Order::GRBG, BayerFormat::Order::GBRG,
                       BayerFormat::Order::BGGR}) {
        const BayerFormat format(order, 12);
        const PlaneOffset r = format.planeOffset(BayerPlane::R), gr = format.planeOffset(BayerPlane::Gr),
                          gb = format.planeOffset(BayerPlane::Gb), b = format.planeOffset(BayerPlane::B);
        EXPECT_EQ(format.colourAt(r.x, r.y), CfaColour::Red) << format.toString();
        EXPECT_EQ(format.colourAt(gr.x, gr.y), CfaColour::Green);
        EXPECT_EQ(format.colourAt(gb.x, gb.y), CfaColour::Green);
        EXPECT_EQ(format.colourAt(b.x, b.y), CfaColour::Blue);
        EXPECT_EQ(gr.y, r.y) << "Gr shares the red row";
        EXPECT_EQ(gb.y, b.y) << "Gb shares the blue row";
        EXPECT_FALSE(gr.x == gb.x && gr.y == gb.y);
    }
}

TEST(BayerFormat, BytesPerLine) {
    EXPECT_EQ(BayerFormat(BayerFormat::Order::RGGB, 12).bytesPerLine(640), 1280u);
    EXPECT_EQ(BayerFormat(BayerFormat::Order::RGGB, 10, BayerFormat::Packing::CSI2).bytesPerLine(640), 800u);
    EXPECT_EQ(BayerFormat(BayerFormat::Order::RGGB, 12, BayerFormat::Packing::CSI2).bytesPerLine(640), 960u);
}
