#include "isp/bayer_format.h"

#include <array>
#include <cctype>

namespace stereoisp {
namespace {

struct OrderInfo {
    BayerFormat::Order order;
    const char* name;
    // Colour of the 2x2 tile in row-major order: (0,0), (1,0), (0,1), (1,1).
    std::array<CfaColour, 4> tile;
};

constexpr CfaColour R = CfaColour::Red, G = CfaColour::Green, B = CfaColour::Blue;
constexpr std::array<OrderInfo, 4> kOrders{{
    {BayerFormat::Order::RGGB, "RGGB", {R, G, G, B}},
    {BayerFormat::Order::GRBG, "GRBG", {G, R, B, G}},
    {BayerFormat::Order::GBRG, "GBRG", {G, B, R, G}},
    {BayerFormat::Order::BGGR, "BGGR", {B, G, G, R}},
}};

const OrderInfo& info(BayerFormat::Order order) { return kOrders[static_cast<int>(order)]; }

}  // namespace

std::optional<BayerFormat::Order> BayerFormat::orderFromString(const std::string& text) {
    std::string upper;
    for (char c : text) upper += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    for (const auto& entry : kOrders)
        if (upper == entry.name) return entry.order;
    return std::nullopt;
}

std::string BayerFormat::orderName(Order order) { return info(order).name; }

std::optional<BayerFormat> BayerFormat::fromString(const std::string& text) {
    if (text.size() < 4) return std::nullopt;
    auto order = orderFromString(text.substr(0, 4));
    if (!order) return std::nullopt;
    std::string rest = text.substr(4);
    Packing packing = Packing::None;
    if (!rest.empty() && (rest.back() == 'P' || rest.back() == 'p')) {
        packing = Packing::CSI2;
        rest.pop_back();
    }
    unsigned depth = 16;
    if (!rest.empty()) {
        for (char c : rest)
            if (!std::isdigit(static_cast<unsigned char>(c))) return std::nullopt;
        depth = static_cast<unsigned>(std::stoul(rest));
    }
    BayerFormat format(*order, depth, packing);
    if (!format.isValid()) return std::nullopt;
    return format;
}

std::string BayerFormat::toString() const {
    std::string text = info(order_).name + std::to_string(bitDepth_);
    if (packing_ == Packing::CSI2) text += "P";
    return text;
}

bool BayerFormat::isValid() const {
    if (packing_ == Packing::CSI2) return bitDepth_ == 10 || bitDepth_ == 12;
    return bitDepth_ >= 8 && bitDepth_ <= 16;
}

CfaColour BayerFormat::colourAt(int x, int y) const {
    return info(order_).tile[(y & 1) * 2 + (x & 1)];
}

PlaneOffset BayerFormat::planeOffset(BayerPlane plane) const {
    const auto& tile = info(order_).tile;
    auto find = [&](CfaColour colour, int rowWanted) -> PlaneOffset {
        for (int i = 0; i < 4; ++i) {
            PlaneOffset offset{i % 2, i / 2};
            if (tile[i] == colour && (rowWanted < 0 || offset.y == rowWanted)) return offset;
        }
        return {0, 0};
    };
    const PlaneOffset red = find(CfaColour::Red, -1);
    switch (plane) {
    case BayerPlane::R: return red;
    case BayerPlane::Gr: return find(CfaColour::Green, red.y);
    case BayerPlane::Gb: return find(CfaColour::Green, 1 - red.y);
    case BayerPlane::B: return find(CfaColour::Blue, -1);
    }
    return red;
}

std::size_t BayerFormat::bytesPerLine(unsigned width) const {
    // CSI-2 packs whole groups (4 samples in 5 bytes, 2 in 3): a partial group takes a full one.
    if (packing_ == Packing::CSI2)
        return bitDepth_ == 10 ? (static_cast<std::size_t>(width) + 3) / 4 * 5 : (static_cast<std::size_t>(width) + 1) / 2 * 3;
    return static_cast<std::size_t>(width) * (bitDepth_ <= 8 ? 1 : 2);
}

}  // namespace stereoisp
