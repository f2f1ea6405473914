#include "capture/sensor_gain_law.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <sstream>

namespace stereoisp {
namespace {

struct KnownSensor {
    const char* name;
    SensorGainLaw::Kind kind;
    double parameter;
};

// The laws the sensors' datasheets give for their analogue-gain register (as libcamera's
// Raspberry Pi sensor helpers implement them).
using Kind = SensorGainLaw::Kind;
constexpr KnownSensor kKnownSensors[] = {
    {"imx219", Kind::Reciprocal, 256},   // 256 / (256 - code)
    {"imx477", Kind::Reciprocal, 1024},  // 1024 / (1024 - code); the IMX378 is the same die
    {"imx378", Kind::Reciprocal, 1024},
    {"imx519", Kind::Reciprocal, 1024},
    {"imx708", Kind::Reciprocal, 1024},
    {"imx290", Kind::Decibel, 0.3},  // 0.3 dB per code; the IMX327 and IMX462 share the register
    {"imx327", Kind::Decibel, 0.3},
    {"imx462", Kind::Decibel, 0.3},
    {"imx296", Kind::Decibel, 0.1},  // 0.1 dB per code
    {"ov5647", Kind::Linear, 16},   // code / 16
    {"ov9281", Kind::Linear, 16},
};

std::string lowered(std::string text) {
    std::transform(text.begin(), text.end(), text.begin(), [](unsigned char c) { return std::tolower(c); });
    return text;
}

}  // namespace

SensorGainLaw SensorGainLaw::linear(double unityCode) { return {Kind::Linear, unityCode, ""}; }

std::optional<SensorGainLaw> SensorGainLaw::forSensor(const std::string& sensor) {
    std::string name = lowered(sensor);
    // "imx219_noir" (a tuning file's variant) and "imx219 10-0010" (a sub-device's name) are IMX219s.
    name = name.substr(0, name.find_first_of("_ "));
    for (const KnownSensor& known : kKnownSensors)
        if (name == known.name) return SensorGainLaw(known.kind, known.parameter, known.name);
    return std::nullopt;
}

std::string SensorGainLaw::knownSensors() {
    std::string names;
    for (const KnownSensor& known : kKnownSensors) names += (names.empty() ? "" : ", ") + std::string(known.name);
    return names;
}

double SensorGainLaw::gain(double code) const {
    switch (kind_) {
    case Kind::Linear: return code / parameter_;
    case Kind::Reciprocal: return parameter_ / std::max(parameter_ - code, 1e-9);
    case Kind::Decibel: return std::pow(10.0, code * parameter_ / 20);
    }
    return 1;
}

double SensorGainLaw::code(double gain) const {
    switch (kind_) {
    case Kind::Linear: return gain * parameter_;
    case Kind::Reciprocal: return parameter_ - parameter_ / gain;
    case Kind::Decibel: return 20 * std::log10(gain) / parameter_;
    }
    return 0;
}

std::string SensorGainLaw::description() const {
    std::ostringstream text;
    if (!name_.empty()) text << name_ << ": ";
    switch (kind_) {
    case Kind::Linear: text << "linear, unity at " << parameter_; break;
    case Kind::Reciprocal: text << parameter_ << " / (" << parameter_ << " - code)"; break;
    case Kind::Decibel: text << parameter_ << " dB per code"; break;
    }
    return text.str();
}

}  // namespace stereoisp
