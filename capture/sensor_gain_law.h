#pragma once
// How a sensor's analogue-gain control value (the register code its V4L2 driver exposes)
// maps to a gain multiplier. UVC and most industrial cameras count linearly (unity at some
// code); CSI-2 sensors do not: an IMX219's code c means 256 / (256 - c), an IMX290's steps are
// 0.3 dB. libcamera knows each law (its IPA's sensor helpers); a V4L2 capture of such a sensor
// must know it too, or the rig's exposure loop and the noise model read the gain wrongly.
//
// A value type: copyable, no state beyond the law and its parameter.

#include <optional>
#include <string>

namespace stereoisp {

class SensorGainLaw {
public:
    // Codes linear in gain, `unityCode` meaning 1x (e.g. 16 for a code in 1/16 steps).
    static SensorGainLaw linear(double unityCode);
    // The law of a sensor by name (imx219, imx477, ov5647, ...; case-insensitive, a tuning file's
    // variant suffix such as "_noir" ignored); nullopt for a sensor the table does not know.
    static std::optional<SensorGainLaw> forSensor(const std::string& sensor);
    // The sensor names forSensor knows, "imx219, imx477, ...", for help texts and errors.
    static std::string knownSensors();

    double gain(double code) const;  // the multiplier a control value means
    double code(double gain) const;  // the control value for a multiplier (not rounded)
    // "linear, unity at 16" or "imx219: 256 / (256 - code)".
    std::string description() const;

    // Linear: code / parameter; Reciprocal: parameter / (parameter - code); Decibel: parameter
    // dB per code step.
    enum class Kind { Linear, Reciprocal, Decibel };

private:
    SensorGainLaw(Kind kind, double parameter, std::string name)
        : kind_(kind), parameter_(parameter), name_(std::move(name)) {}

    Kind kind_;
    double parameter_;
    std::string name_;
};

}  // namespace stereoisp
