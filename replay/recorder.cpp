#include "replay/recorder.h"

#include <chrono>
#include <cstdio>

#include <spdlog/spdlog.h>

#include "isp/mosaic.h"
#include "proto/image_message.h"

namespace stereoisp {
namespace {

int64_t wallNowNs() {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Recordings hold unpacked samples whatever the sensor's packing.
BayerFormat storedFormat(const SensorInfo& sensor) {
    return BayerFormat(sensor.format.order(), sensor.format.bitDepth(), BayerFormat::Packing::None);
}

void setMeta(const RawFrame& frame, v1::FrameMeta& meta) {
    meta.set_sensor_sequence(frame.sensorSequence);
    meta.set_exposure_us(frame.controls.exposureUs);
    meta.set_analogue_gain(frame.controls.analogueGain);
}

}  // namespace

v1::RecordingHeader headerForSensor(const SensorInfo& sensor, const RecorderOptions& options) {
    v1::RecordingHeader header = options.baseHeader.value_or(v1::RecordingHeader{});
    header.set_width(sensor.width);
    header.set_height(sensor.height);
    header.set_cfa(BayerFormat::orderName(sensor.format.order()));
    header.set_bit_depth(sensor.format.bitDepth());
    header.set_packing("none");
    header.set_black_level(sensor.blackLevel);
    header.set_white_level(sensor.whiteLevel);
    header.mutable_noise()->set_a(sensor.noise.a);
    header.mutable_noise()->set_b(sensor.noise.b);
    if (sensor.secondaryNoise) {
        header.mutable_secondary_noise()->set_a(sensor.secondaryNoise->a);
        header.mutable_secondary_noise()->set_b(sensor.secondaryNoise->b);
    }
    header.mutable_calibration()->set_max_disparity(sensor.maxDisparity);
    if (sensor.rig) *header.mutable_calibration()->mutable_rig() = rigToMessage(*sensor.rig);
    else header.mutable_calibration()->clear_rig();
    if (sensor.colour) *header.mutable_colour() = colourToMessage(*sensor.colour);
    else header.clear_colour();
    if (sensor.colourTuning) *header.mutable_colour_tuning() = colourTuningToMessage(*sensor.colourTuning);
    else header.clear_colour_tuning();
    if (sensor.lensShading) *header.mutable_primary_lens_shading() = lensShadingToMessage(*sensor.lensShading);
    else header.clear_primary_lens_shading();
    if (sensor.secondaryLensShading) *header.mutable_secondary_lens_shading() = lensShadingToMessage(*sensor.secondaryLensShading);
    else header.clear_secondary_lens_shading();
    if (sensor.sensorArea) *header.mutable_primary_sensor_area() = sensorAreaToMessage(*sensor.sensorArea);
    else header.clear_primary_sensor_area();
    if (!options.provenance.empty()) header.set_provenance(options.provenance);
    header.set_created_by("stereoisp 0.1.0 recorder");
    header.set_created_wall_ns(wallNowNs());
    return header;
}

v1::RawPairRecord recordForPair(const RawPair& pair, const SensorInfo& sensor) {
    const BayerFormat format = storedFormat(sensor);
    v1::RawPairRecord record;
    record.set_index(pair.sequence);
    record.mutable_primary_time()->set_monotonic_ns(pair.primary.captured.monotonicNs);
    record.mutable_primary_time()->set_wall_ns(pair.primary.captured.wallNs);
    record.mutable_secondary_time()->set_monotonic_ns(pair.secondary.captured.monotonicNs);
    record.mutable_secondary_time()->set_wall_ns(pair.secondary.captured.wallNs);
    const auto primary = packSamples(pair.primary.samples, sensor.width, sensor.height, format);
    const auto secondary = packSamples(pair.secondary.samples, sensor.width, sensor.height, format);
    record.set_primary(primary.data(), primary.size());
    record.set_secondary(secondary.data(), secondary.size());
    setMeta(pair.primary, *record.mutable_primary_meta());
    setMeta(pair.secondary, *record.mutable_secondary_meta());
    if (!pair.scene.empty()) record.set_scene(pair.scene);
    if (pair.noise) {
        record.mutable_noise()->set_a(pair.noise->a);
        record.mutable_noise()->set_b(pair.noise->b);
    }
    if (pair.secondaryNoise) {
        record.mutable_secondary_noise()->set_a(pair.secondaryNoise->a);
        record.mutable_secondary_noise()->set_b(pair.secondaryNoise->b);
    }
    if (pair.truth) {
        if (!pair.truth->primaryRgb.empty()) encodeImage(pair.truth->primaryRgb, *record.mutable_truth()->mutable_primary_rgb());
        if (!pair.truth->disparity.empty()) encodeImage(pair.truth->disparity, *record.mutable_truth()->mutable_disparity());
    }
    return record;
}

PairRecorder::PairRecorder(const SensorInfo& sensor, RecorderOptions options)
    : sensor_(sensor), options_(std::move(options)), header_(headerForSensor(sensor_, options_)) {
    openNext();
}

std::filesystem::path PairRecorder::nameOf(std::size_t index) const {
    if (options_.rotateBytes == 0 && options_.rotateNs == 0) return options_.path;
    char suffix[16];
    std::snprintf(suffix, sizeof suffix, "-%04zu", index);
    std::filesystem::path name = options_.path;
    const std::string extension = name.has_extension() ? name.extension().string() : ".sisp";
    name.replace_filename(name.stem().string() + suffix + extension);
    return name;
}

void PairRecorder::openNext() {
    writer_.reset();  // closes the previous file first
    const std::filesystem::path path = nameOf(files_.size());
    writer_ = std::make_unique<RecordingWriter>(path, header_);
    files_.push_back(path);
    fileStartNs_ = 0;
}

void PairRecorder::append(const RawPair& pair) {
    const int64_t at = pair.primary.captured.monotonicNs;
    const bool full = options_.rotateBytes > 0 && writer_->bytes() >= options_.rotateBytes;
    const bool old = options_.rotateNs > 0 && writer_->records() > 0 && at - fileStartNs_ >= options_.rotateNs;
    if ((full || old) && writer_->records() > 0) openNext();
    if (writer_->records() == 0) fileStartNs_ = at;
    writer_->append(recordForPair(pair, sensor_));
    ++records_;
}

RecordingTee::RecordingTee(std::unique_ptr<PairSource> source, std::optional<RecorderOptions> options)
    : source_(std::move(source)) {
    if (options) startRecording(std::move(*options));
}

void RecordingTee::startRecording(RecorderOptions options) {
    std::lock_guard lock(mutex_);
    if (recorder_) throw RecordingError("already recording to " + state_.path + "; stop that recording first");
    recorder_ = std::make_unique<PairRecorder>(source_->sensor(), std::move(options));
    state_ = State{true, recorder_->files().front().string(), 0, ""};
    spdlog::info("recording the raw input to {}", state_.path);
}

std::vector<std::filesystem::path> RecordingTee::stopRecording() {
    std::unique_ptr<PairRecorder> recorder;
    {
        std::lock_guard lock(mutex_);
        recorder = std::move(recorder_);
        state_.recording = false;
    }
    if (!recorder) return {};
    spdlog::info("recording stopped: {} pairs in {}", recorder->records(), state_.path);
    return recorder->files();  // the writer closes (and flushes) as `recorder` goes
}

RecordingTee::State RecordingTee::state() const {
    std::lock_guard lock(mutex_);
    return state_;
}

std::optional<RawPair> RecordingTee::next() {
    std::optional<RawPair> pair = source_->next();
    std::lock_guard lock(mutex_);
    if (pair && recorder_) {
        try {
            recorder_->append(*pair);
            ++state_.recorded;
        } catch (const std::exception& e) {
            state_.error = e.what();
            state_.recording = false;
            spdlog::error("recording stopped after {} pairs: {}; processing and publishing go on", recorder_->records(),
                          state_.error);
            recorder_.reset();
        }
    }
    return pair;
}

}  // namespace stereoisp
