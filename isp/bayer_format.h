#pragma once
// A Bayer colour filter array layout as a value type: the 2x2 order, the bit depth of each
// sample and how samples are packed in memory. Cheap to copy, compared by value.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

namespace stereoisp {

enum class CfaColour : uint8_t { Red, Green, Blue };

// The four half-resolution planes of a mosaic in a fixed order, whatever the CFA:
// red, green on red rows, green on blue rows, blue.
enum class BayerPlane : uint8_t { R = 0, Gr = 1, Gb = 2, B = 3 };
constexpr int kBayerPlanes = 4;

struct PlaneOffset {
    int x;  // column inside the 2x2 tile
    int y;  // row inside the 2x2 tile
};

class BayerFormat {
public:
    enum class Order : uint8_t { RGGB, GRBG, GBRG, BGGR };
    enum class Packing : uint8_t {
        None,  // the smallest container: one byte per 8-bit sample, else a little-endian uint16
               // with the value in the low bits (V4L2's SRGGB8 / SRGGB10 / ..., libcamera's 'None')
        CSI2,  // MIPI CSI-2 packing (10-bit: 4 samples in 5 bytes, 12-bit: 2 in 3)
    };

    BayerFormat() = default;
    BayerFormat(Order order, unsigned bitDepth, Packing packing = Packing::None)
        : order_(order), bitDepth_(bitDepth), packing_(packing) {}

    // Parses "RGGB" (16-bit container), "RGGB12" or "RGGB10P" (CSI-2 packed).
    static std::optional<BayerFormat> fromString(const std::string& text);
    static std::optional<Order> orderFromString(const std::string& text);
    static std::string orderName(Order order);

    std::string toString() const;
    bool isValid() const;

    Order order() const { return order_; }
    unsigned bitDepth() const { return bitDepth_; }
    Packing packing() const { return packing_; }

    CfaColour colourAt(int x, int y) const;
    PlaneOffset planeOffset(BayerPlane plane) const;
    // Bytes one row of `width` samples occupies in this packing.
    std::size_t bytesPerLine(unsigned width) const;

    bool operator==(const BayerFormat& other) const {
        return order_ == other.order_ && bitDepth_ == other.bitDepth_ && packing_ == other.packing_;
    }
    bool operator!=(const BayerFormat& other) const { return !(*this == other); }

private:
    Order order_ = Order::RGGB;
    unsigned bitDepth_ = 16;
    Packing packing_ = Packing::None;
};

}  // namespace stereoisp
