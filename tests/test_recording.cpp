#include <gtest/gtest.h>
#include <zlib.h>

#include "common/byte_order.h"
#include "recording_fixture.h"
#include "replay/recorder.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;

namespace {

void expectIntactRecords(RecordingReader& reader, std::vector<uint16_t> firstSamples) {
    ASSERT_EQ(reader.size(), firstSamples.size());
    for (std::size_t i = 0; i < firstSamples.size(); ++i) {
        const RawPair pair = reader.read(i);
        ASSERT_EQ(pair.primary.samples.size(), 16u * 8u);
        EXPECT_EQ(pair.primary.samples[0], firstSamples[i]);
        EXPECT_EQ(pair.secondary.samples[5], firstSamples[i] + 1000);
    }
}

// Why a recording with this header is refused ("accepted" when it is read), written to `file`.
std::string refusalOf(const std::filesystem::path& file, const v1::RecordingHeader& header) {
    writeFile(file, encodeFileHeader(header) + encodeRecord(smallRecord(0)));
    try {
        RecordingReader broken(file);
    } catch (const RecordingError& e) {
        return e.what();
    }
    return "accepted";
}

// The sensor a plain small recording describes, as a base to change.
SensorInfo plainSensor(const std::filesystem::path& file) {
    writeFile(file, encodeFileHeader(smallHeader()) + encodeRecord(smallRecord(0)));
    return RecordingReader(file).sensor();
}

}  // namespace

TEST(Recording, RoundTripsHeaderRecordsAndTimestamps) {
    TempDir dir;
    writeSmallRecording(dir / "a.sisp", 3);
    RecordingReader reader(dir / "a.sisp");
    EXPECT_TRUE(reader.damage().empty());
    EXPECT_EQ(reader.sensor().width, 16u);
    EXPECT_EQ(reader.sensor().format.toString(), "RGGB12");
    EXPECT_EQ(reader.sensor().blackLevel, 256u);
    EXPECT_DOUBLE_EQ(reader.sensor().noise.a, 0.01);
    EXPECT_EQ(reader.header().provenance(), "unit test");
    expectIntactRecords(reader, {1000, 1001, 1002});
    const RawPair pair = reader.read(2);
    EXPECT_EQ(pair.primary.captured.monotonicNs, 2000000);
    EXPECT_EQ(pair.secondary.captured.monotonicNs, 2000500);
    EXPECT_EQ(pair.sequence, 2u);
    EXPECT_FALSE(pair.truth);
}

TEST(Recording, TruncatedFileKeepsEveryCompleteRecordAndReportsTheTornTail) {
    TempDir dir;
    writeSmallRecording(dir / "full.sisp", 4);
    const std::string bytes = readFile(dir / "full.sisp");
    const std::size_t twoRecords = recordOffset(2);
    // Cut inside the third record's header, inside its payload, and one byte short of its end.
    for (std::size_t cut : {twoRecords + 5, twoRecords + 100, twoRecords + recordBytes(2) - 1}) {
        writeFile(dir / "cut.sisp", bytes.substr(0, cut));
        RecordingReader reader(dir / "cut.sisp");
        expectIntactRecords(reader, {1000, 1001});
        ASSERT_EQ(reader.damage().size(), 1u) << "cut at " << cut;
        EXPECT_NE(reader.damage()[0].what.find("torn tail"), std::string::npos);
        EXPECT_EQ(reader.damage()[0].offset, twoRecords);
    }
    writeFile(dir / "cut.sisp", bytes.substr(0, twoRecords));  // cut exactly between records
    RecordingReader clean(dir / "cut.sisp");
    EXPECT_EQ(clean.size(), 2u);
    EXPECT_TRUE(clean.damage().empty());
}

TEST(Recording, BitFlipInAPayloadLosesOnlyThatRecord) {
    TempDir dir;
    writeSmallRecording(dir / "a.sisp", 4);
    std::string bytes = readFile(dir / "a.sisp");
    bytes[recordOffset(1) + 40] ^= 0x10;  // inside record 1's payload
    writeFile(dir / "a.sisp", bytes);
    RecordingReader reader(dir / "a.sisp");
    expectIntactRecords(reader, {1000, 1002, 1003});
    ASSERT_EQ(reader.damage().size(), 1u);
    EXPECT_NE(reader.damage()[0].what.find("checksum"), std::string::npos);
    EXPECT_NE(reader.damageSummary().find("a.sisp"), std::string::npos);
}

TEST(Recording, CorruptRecordHeaderIsSkippedByResynchronising) {
    TempDir dir;
    writeSmallRecording(dir / "a.sisp", 4);
    std::string bytes = readFile(dir / "a.sisp");
    bytes[recordOffset(1) + 5] ^= 0xFF;  // record 1's size field
    writeFile(dir / "a.sisp", bytes);
    RecordingReader reader(dir / "a.sisp");
    expectIntactRecords(reader, {1000, 1002, 1003});
    ASSERT_EQ(reader.damage().size(), 1u);
    EXPECT_EQ(reader.damage()[0].length, recordBytes(1));
}

TEST(Recording, RandomBitFlipsNeverCrashAndKeepEarlierRecords) {
    TempDir dir;
    writeSmallRecording(dir / "a.sisp", 5);
    const std::string original = readFile(dir / "a.sisp");
    std::mt19937 rng(5);
    for (int trial = 0; trial < 200; ++trial) {
        std::string bytes = original;
        const std::size_t at = headerBytes() + rng() % (original.size() - headerBytes());
        bytes[at] ^= static_cast<char>(1 << (rng() % 8));
        writeFile(dir / "b.sisp", bytes);
        RecordingReader reader(dir / "b.sisp");
        std::size_t damagedRecord = 0;
        while (recordOffset(damagedRecord + 1) <= at) ++damagedRecord;
        EXPECT_EQ(reader.size(), 4u) << "flip at " << at;
        EXPECT_EQ(reader.damage().size(), 1u);
        for (std::size_t i = 0; i < damagedRecord && i < reader.size(); ++i)
            EXPECT_EQ(reader.read(i).primary.samples[0], 1000 + i);
    }
}

TEST(Recording, RefusesFilesThatAreNotRecordings) {
    TempDir dir;
    writeFile(dir / "png.sisp", "\x89PNG\r\n\x1a\n and then some bytes");
    try {
        RecordingReader reader(dir / "png.sisp");
        FAIL() << "accepted a file with the wrong magic";
    } catch (const RecordingError& e) {
        EXPECT_NE(std::string(e.what()).find("bad magic"), std::string::npos) << e.what();
    }
    writeFile(dir / "empty.sisp", "");
    EXPECT_THROW(RecordingReader(dir / "empty.sisp"), RecordingError);
    try {
        RecordingReader reader(dir / "missing.sisp");
        FAIL();
    } catch (const RecordingError& e) {
        EXPECT_NE(std::string(e.what()).find("not found"), std::string::npos);
    }
}

TEST(Recording, CorruptHeaderIsReportedAsSuch) {
    TempDir dir;
    writeSmallRecording(dir / "a.sisp", 1);
    std::string bytes = readFile(dir / "a.sisp");
    bytes[20] ^= 0x01;
    writeFile(dir / "a.sisp", bytes);
    try {
        RecordingReader reader(dir / "a.sisp");
        FAIL();
    } catch (const RecordingError& e) {
        EXPECT_NE(std::string(e.what()).find("header is corrupt"), std::string::npos) << e.what();
    }
}

TEST(Recording, UnknownCfaIsNamed) {
    TempDir dir;
    writeFile(dir / "a.sisp", encodeFileHeader(smallHeader(16, 8, "RGBW")) + encodeRecord(smallRecord(0)));
    try {
        RecordingReader reader(dir / "a.sisp");
        FAIL();
    } catch (const RecordingError& e) {
        EXPECT_NE(std::string(e.what()).find("unknown CFA order 'RGBW'"), std::string::npos) << e.what();
    }
    EXPECT_THROW(RecordingWriter(dir / "b.sisp", smallHeader(16, 8, "RGBW")), RecordingError);
    EXPECT_THROW(RecordingWriter(dir / "c.sisp", smallHeader(15, 8)), RecordingError) << "odd width";
}

TEST(Recording, MismatchedFrameSizesAreRefusedAndSkipped) {
    TempDir dir;
    RecordingWriter writer(dir / "a.sisp", smallHeader());
    EXPECT_THROW(writer.append(smallRecord(0, 16, 6)), RecordingError);
    writer.append(smallRecord(0));
    // A foreign writer that ignores the header: the reader names the record and the sizes.
    std::string bytes = readFile(dir / "a.sisp") + encodeRecord(smallRecord(1, 8, 8)) + encodeRecord(smallRecord(2));
    writeFile(dir / "a.sisp", bytes);
    RecordingReader reader(dir / "a.sisp");
    ASSERT_EQ(reader.size(), 2u);
    EXPECT_EQ(reader.read(1).primary.samples[0], 1002);
    ASSERT_EQ(reader.damage().size(), 1u);
    EXPECT_NE(reader.damage()[0].what.find("primary frame holds 128 bytes, expected 256"), std::string::npos)
        << reader.damage()[0].what;
}

TEST(Recording, StoresGroundTruthAndPerRecordNoise) {
    TempDir dir;
    RecordingWriter writer(dir / "a.sisp", smallHeader());
    v1::RawPairRecord record = smallRecord(0);
    cv::Mat rgb(8, 16, CV_8UC3, cv::Scalar(1, 2, 3));
    cv::Mat disparity(8, 16, CV_32FC1, cv::Scalar(4.5f));
    encodeImage(rgb, *record.mutable_truth()->mutable_primary_rgb());
    encodeImage(disparity, *record.mutable_truth()->mutable_disparity());
    record.mutable_noise()->set_a(0.05);
    writer.append(record);
    RecordingReader reader(dir / "a.sisp");
    const RawPair pair = reader.read(0);
    ASSERT_TRUE(pair.truth);
    EXPECT_EQ(pair.truth->primaryRgb.at<cv::Vec3b>(3, 3), cv::Vec3b(1, 2, 3));
    EXPECT_EQ(pair.truth->disparity.at<float>(7, 15), 4.5f);
    ASSERT_TRUE(pair.noise);
    EXPECT_DOUBLE_EQ(pair.noise->a, 0.05);
}

// Issue: a size field far beyond the file behind a valid prefix checksum made the reader
// allocate it (1.2 GB) and give up on everything after it.
TEST(Recording, OversizedRecordHeaderIsSkippedWithoutAllocatingIt) {
    TempDir dir;
    writeSmallRecording(dir / "a.sisp", 4);
    std::string bytes = readFile(dir / "a.sisp");
    std::string bogus = "SREC";
    putU32(bogus, (1u << 30) - 1);  // within the format's limit, far beyond this file
    putU32(bogus, 0);
    putU32(bogus, static_cast<uint32_t>(::crc32(0L, reinterpret_cast<const Bytef*>(bogus.data()), 12)));
    bytes.insert(recordOffset(2), bogus);
    writeFile(dir / "a.sisp", bytes);
    RecordingReader reader(dir / "a.sisp");
    expectIntactRecords(reader, {1000, 1001, 1002, 1003});
    ASSERT_EQ(reader.damage().size(), 1u);
    EXPECT_EQ(reader.damage()[0].length, 16u) << reader.damageSummary();

    // Cut inside the last record's payload: still a torn tail, named so.
    writeSmallRecording(dir / "b.sisp", 3);
    bytes = readFile(dir / "b.sisp");
    writeFile(dir / "b.sisp", bytes.substr(0, bytes.size() - 10));
    RecordingReader torn(dir / "b.sisp");
    EXPECT_EQ(torn.size(), 2u);
    ASSERT_EQ(torn.damage().size(), 1u);
    EXPECT_EQ(torn.damage()[0].what.rfind("torn tail", 0), 0u) << torn.damageSummary();
}

// Issue: a ground-truth image with the wrong byte count (checksums valid) stopped the replay.
TEST(Recording, DamagedGroundTruthDropsTheTruthNotThePair) {
    TempDir dir;
    RecordingWriter writer(dir / "a.sisp", smallHeader());
    v1::RawPairRecord record = smallRecord(0);
    encodeImage(cv::Mat(8, 16, CV_8UC3, cv::Scalar(1, 2, 3)), *record.mutable_truth()->mutable_primary_rgb());
    record.mutable_truth()->mutable_primary_rgb()->mutable_data()->resize(100);  // 384 expected
    writer.append(record);
    writer.append(smallRecord(1));
    RecordingReader reader(dir / "a.sisp");
    ASSERT_EQ(reader.size(), 2u);
    const RawPair pair = reader.read(0);
    EXPECT_FALSE(pair.truth);
    EXPECT_EQ(pair.primary.samples[0], 1000);
    EXPECT_EQ(reader.truthDropped(), 1u);
}

// Issue: a disparity hint of 1e5 crashed the matcher; the header is range-checked now.
TEST(Recording, DisparityHintBeyondTheMatchersRangeIsRefused) {
    TempDir dir;
    v1::RecordingHeader header = smallHeader();
    header.mutable_calibration()->set_max_disparity(1e5f);
    writeFile(dir / "a.sisp", encodeFileHeader(header) + encodeRecord(smallRecord(0)));
    try {
        RecordingReader reader(dir / "a.sisp");
        FAIL();
    } catch (const RecordingError& e) {
        EXPECT_NE(std::string(e.what()).find("disparity hint 100000"), std::string::npos) << e.what();
    }
}

// The lenses' shading tables travel in the header; a table that cannot be one, or one of
// another frame size, refuses the recording by name.
TEST(Recording, LensShadingTablesRoundTripAndBadOnesAreNamed) {
    TempDir dir;
    LensShading shading;
    shading.imageSize = {16, 8};
    for (int c = 0; c < 3; ++c) shading.gains[c] = cv::Mat(2, 4, CV_32FC1, cv::Scalar(1.0f + 0.25f * c));
    shading.gains[1].at<float>(1, 3) = 2.5f;
    v1::RecordingHeader header = smallHeader();
    *header.mutable_colour() = colourToMessage(ColourMetadata{});
    *header.mutable_primary_lens_shading() = lensShadingToMessage(shading);
    writeFile(dir / "a.sisp", encodeFileHeader(header) + encodeRecord(smallRecord(0)));
    RecordingReader reader(dir / "a.sisp");
    ASSERT_TRUE(reader.sensor().lensShading);
    EXPECT_FALSE(reader.sensor().secondaryLensShading);
    EXPECT_EQ(reader.sensor().lensShading->grid(), cv::Size(4, 2));
    EXPECT_FLOAT_EQ(reader.sensor().lensShading->gains[1].at<float>(1, 3), 2.5f);
    EXPECT_FLOAT_EQ(reader.sensor().lensShading->gains[2].at<float>(0, 0), 1.5f);

    auto refusal = [&](const v1::RecordingHeader& bad) { return refusalOf(dir / "bad.sisp", bad); };
    v1::RecordingHeader shortTable = header;
    shortTable.mutable_primary_lens_shading()->mutable_blue()->RemoveLast();
    EXPECT_NE(refusal(shortTable).find("lens shading: 7 blue gains for 4x2 cells"), std::string::npos);
    v1::RecordingHeader notAGain = header;
    notAGain.mutable_secondary_lens_shading()->CopyFrom(header.primary_lens_shading());
    notAGain.mutable_secondary_lens_shading()->set_red(0, -1.0f);
    EXPECT_NE(refusal(notAGain).find("red gain"), std::string::npos);
    v1::RecordingHeader otherSize = header;
    otherSize.mutable_primary_lens_shading()->set_image_width(32);
    EXPECT_NE(refusal(otherSize).find("lens shading describes 32x8, the frames are 16x8"), std::string::npos);
}

// Where the primary's frames lie on the sensor travels in the header (through the recorder's
// header too); a crop that cannot hold the frames refuses the recording by name.
TEST(Recording, TheSensorAreaRoundTripsAndABadOneIsNamed) {
    TempDir dir;
    SensorInfo sensor = plainSensor(dir / "plain.sisp");
    EXPECT_FALSE(sensor.sensorArea) << "absent: unknown";
    sensor.sensorArea = SensorArea{{3280, 2464}, {1008, 760, 32, 16}};  // frames 16x8, binned 2x2
    v1::RecordingHeader header = headerForSensor(sensor, {});
    writeFile(dir / "a.sisp", encodeFileHeader(header) + encodeRecord(smallRecord(0)));
    RecordingReader reader(dir / "a.sisp");
    ASSERT_TRUE(reader.sensor().sensorArea);
    EXPECT_EQ(*reader.sensor().sensorArea, *sensor.sensorArea);

    auto refusal = [&](const v1::RecordingHeader& bad) { return refusalOf(dir / "bad.sisp", bad); };
    v1::RecordingHeader outside = header;
    outside.mutable_primary_sensor_area()->set_crop_x(3270);
    const std::string beyond = refusal(outside);
    EXPECT_NE(beyond.find("bad.sisp: sensor area: the crop 32x16 at (3270, 760) of 3280x2464 is not inside the active array"),
              std::string::npos)
        << beyond;
    v1::RecordingHeader upscaled = header;
    upscaled.mutable_primary_sensor_area()->set_crop_width(8);
    const std::string larger = refusal(upscaled);
    EXPECT_NE(larger.find("16x8 frames from a 8x16 crop"), std::string::npos) << larger;
}

// A tuned rig's recording carries its tuning's lens shading (the ALSC tables over the whole
// array, per light), so that a replay corrects the lens as the rig did; a damaged table refuses
// the recording by name.
TEST(Recording, ATuningsLensShadingTablesRoundTripAndBadOnesAreNamed) {
    TempDir dir;
    SensorInfo sensor = plainSensor(dir / "plain.sisp");
    const ColourTuning tuning = readRaspberryPiTuning(findTuningFile("imx219"));
    ASSERT_TRUE(tuning.lensShading);
    sensor.colour = ColourMetadata{};
    sensor.colourTuning = tuning;
    const v1::RecordingHeader header = headerForSensor(sensor, {});
    writeFile(dir / "a.sisp", encodeFileHeader(header) + encodeRecord(smallRecord(0)));
    RecordingReader reader(dir / "a.sisp");
    ASSERT_TRUE(reader.sensor().colourTuning && reader.sensor().colourTuning->lensShading);
    const TunedLensShading& read = *reader.sensor().colourTuning->lensShading;
    const TunedLensShading& written = *tuning.lensShading;
    EXPECT_EQ(read.grid, written.grid);
    EXPECT_EQ(read.luminance, written.luminance);
    EXPECT_EQ(read.luminanceStrength, written.luminanceStrength);
    ASSERT_EQ(read.red.size(), written.red.size());
    ASSERT_EQ(read.blue.size(), written.blue.size());
    ASSERT_GE(written.red.size(), 2u) << "the IMX219's tables per light";
    for (std::size_t i = 0; i < written.red.size(); ++i) {
        EXPECT_EQ(read.red[i].kelvin, written.red[i].kelvin);
        EXPECT_EQ(read.red[i].gains, written.red[i].gains);
    }
    EXPECT_EQ(read.blue.back().gains, written.blue.back().gains);

    auto refusal = [&](const v1::RecordingHeader& bad) { return refusalOf(dir / "bad.sisp", bad); };
    v1::RecordingHeader shortTable = header;
    shortTable.mutable_colour_tuning()->mutable_lens_shading()->mutable_blue(0)->mutable_gains()->RemoveLast();
    const std::string cut = refusal(shortTable);
    EXPECT_NE(cut.find("bad.sisp: colour tuning: lens shading: 191 blue gains for 16x12 cells"), std::string::npos) << cut;
    v1::RecordingHeader backwards = header;
    backwards.mutable_colour_tuning()->mutable_lens_shading()->mutable_red(1)->set_kelvin(1500);
    EXPECT_NE(refusal(backwards).find("red tables' temperatures must ascend"), std::string::npos);
    v1::RecordingHeader zeroGain = header;
    zeroGain.mutable_colour_tuning()->mutable_lens_shading()->set_luminance(7, 0.0f);
    EXPECT_NE(refusal(zeroGain).find("the luminance table holds an impossible gain"), std::string::npos);
    v1::RecordingHeader noGrid = header;
    noGrid.mutable_colour_tuning()->mutable_lens_shading()->set_grid_width(0);
    EXPECT_NE(refusal(noGrid).find("a grid of 0x12 cells"), std::string::npos);
}

// A rig whose cameras differ in noise records the secondary's own model (through the recorder's
// header); a noise model that is not finite and >= 0 refuses the recording by name.
TEST(Recording, TheSecondaryCamerasNoiseRoundTripsAndABadModelIsNamed) {
    TempDir dir;
    SensorInfo sensor = plainSensor(dir / "plain.sisp");
    EXPECT_FALSE(sensor.secondaryNoise) << "absent: the primary's";
    sensor.noise = {1e-3, 2e-5};
    sensor.secondaryNoise = NoiseParams{3e-3, 5e-5};
    v1::RecordingHeader header = headerForSensor(sensor, {});
    v1::RawPairRecord own = smallRecord(0);
    own.mutable_secondary_noise()->set_a(5e-3);
    writeFile(dir / "a.sisp", encodeFileHeader(header) + encodeRecord(own));
    RecordingReader reader(dir / "a.sisp");
    ASSERT_TRUE(reader.read(0).secondaryNoise) << "a pair's own";
    EXPECT_DOUBLE_EQ(reader.read(0).secondaryNoise->a, 5e-3);
    ASSERT_TRUE(reader.sensor().secondaryNoise);
    EXPECT_DOUBLE_EQ(reader.sensor().secondaryNoise->a, 3e-3);
    EXPECT_DOUBLE_EQ(reader.sensor().secondaryNoise->b, 5e-5);
    EXPECT_DOUBLE_EQ(reader.sensor().noise.a, 1e-3);

    auto refusal = [&](const v1::RecordingHeader& bad) { return refusalOf(dir / "bad.sisp", bad); };
    v1::RecordingHeader negative = header;
    negative.mutable_secondary_noise()->set_b(-1e-5);
    const std::string secondary = refusal(negative);
    EXPECT_NE(secondary.find("bad.sisp: secondary: noise model"), std::string::npos) << secondary;
    EXPECT_NE(secondary.find("is not finite and >= 0"), std::string::npos) << secondary;
    v1::RecordingHeader notANumber = header;
    notANumber.mutable_noise()->set_a(std::nan(""));
    EXPECT_NE(refusal(notANumber).find("bad.sisp: noise model a=nan"), std::string::npos) << refusal(notANumber);
}
