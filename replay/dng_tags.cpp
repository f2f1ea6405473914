#include "replay/dng_tags.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <optional>
#include <set>
#include <stdexcept>
#include <vector>

namespace stereoisp {

namespace {

constexpr uint16_t kNewSubFileType = 254, kPhotometric = 262, kSubIfds = 330, kOpcodeList2 = 51009,
                   kNoiseProfile = 51041;
constexpr uint32_t kPhotometricCfa = 32803;
constexpr uint32_t kGainMapOpcode = 9;
constexpr int kMaxIfds = 64, kMaxEntries = 4096;

// Reads the file's bytes in its TIFF byte order (or big-endian, as opcode lists always are);
// every read past the end throws, and the walk gives up on the file.
class Bytes {
public:
    Bytes(const void* data, std::size_t size) : data_(static_cast<const uint8_t*>(data)), size_(size) {}
    bool bigEndian = false;
    std::size_t size() const { return size_; }
    uint8_t u8(std::size_t at) const {
        check(at, 1);
        return data_[at];
    }
    uint16_t u16(std::size_t at) const {
        check(at, 2);
        return bigEndian ? static_cast<uint16_t>(data_[at] << 8 | data_[at + 1])
                         : static_cast<uint16_t>(data_[at + 1] << 8 | data_[at]);
    }
    uint32_t u32(std::size_t at) const {
        check(at, 4);
        const uint8_t* p = data_ + at;
        return bigEndian ? uint32_t{p[0]} << 24 | uint32_t{p[1]} << 16 | uint32_t{p[2]} << 8 | p[3]
                         : uint32_t{p[3]} << 24 | uint32_t{p[2]} << 16 | uint32_t{p[1]} << 8 | p[0];
    }
    double f64(std::size_t at) const {
        const uint64_t high = bigEndian ? u32(at) : u32(at + 4), low = bigEndian ? u32(at + 4) : u32(at);
        const uint64_t bits = high << 32 | low;
        double value;
        std::memcpy(&value, &bits, sizeof value);
        return value;
    }
    float f32(std::size_t at) const {
        const uint32_t bits = u32(at);
        float value;
        std::memcpy(&value, &bits, sizeof value);
        return value;
    }
    void check(std::size_t at, std::size_t length) const {
        if (at > size_ || length > size_ - at) throw std::out_of_range("past the end of the file");
    }

private:
    const uint8_t* data_;
    std::size_t size_;
};

struct IfdEntry {
    uint16_t type = 0;
    uint32_t count = 0;
    std::size_t valueAt = 0;  // where the value is: inline in the entry or at its offset
};

std::size_t typeSize(uint16_t type) {
    switch (type) {
        case 1: case 2: case 6: case 7: return 1;
        case 3: case 8: return 2;
        case 4: case 9: case 11: case 13: return 4;
        case 5: case 10: case 12: return 8;
        default: return 0;
    }
}

uint32_t integerValue(const Bytes& file, const IfdEntry& entry, uint32_t index = 0) {
    if (entry.type == 3) return file.u16(entry.valueAt + 2 * index);
    if (entry.type == 4 || entry.type == 13) return file.u32(entry.valueAt + 4 * index);
    if (entry.type == 1) return file.u8(entry.valueAt + index);
    throw std::out_of_range("not an integer tag");
}

// The tags wanted of the CFA raw image's IFD.
struct RawIfdTags {
    std::pair<std::size_t, std::size_t> opcodeList2{0, 0};  // where and how many bytes; {0, 0}: none
    std::optional<IfdEntry> noiseProfile;                   // the raw IFD's, else the first IFD's that has one
};

// The first IFD holding the CFA raw image (NewSubFileType 0), searched through IFD chains and
// SubIFDs.
RawIfdTags rawIfdTags(const Bytes& file) {
    std::vector<std::size_t> pending{file.u32(4)};
    std::set<std::size_t> seen;
    std::optional<IfdEntry> firstNoiseProfile;
    while (!pending.empty() && static_cast<int>(seen.size()) < kMaxIfds) {
        const std::size_t ifd = pending.back();
        pending.pop_back();
        if (ifd == 0 || !seen.insert(ifd).second) continue;
        const uint16_t entries = file.u16(ifd);
        if (entries > kMaxEntries) continue;
        uint32_t subFileType = 0, photometric = 0;
        RawIfdTags tags;
        for (uint16_t e = 0; e < entries; ++e) {
            const std::size_t at = ifd + 2 + 12 * std::size_t{e};
            const uint16_t tag = file.u16(at);
            IfdEntry entry{file.u16(at + 2), file.u32(at + 4), at + 8};
            const std::size_t bytes = typeSize(entry.type) * entry.count;
            if (typeSize(entry.type) == 0) continue;
            if (bytes > 4) entry.valueAt = file.u32(at + 8);
            if (tag == kNewSubFileType && entry.count >= 1) subFileType = integerValue(file, entry);
            if (tag == kPhotometric && entry.count >= 1) photometric = integerValue(file, entry);
            if (tag == kOpcodeList2 && entry.type == 7) tags.opcodeList2 = {entry.valueAt, entry.count};
            if (tag == kNoiseProfile) tags.noiseProfile = entry;
            if (tag == kSubIfds)
                for (uint32_t i = 0; i < std::min<uint32_t>(entry.count, kMaxIfds); ++i)
                    pending.push_back(integerValue(file, entry, i));
        }
        pending.push_back(file.u32(ifd + 2 + 12 * std::size_t{entries}));  // the next IFD of the chain
        if (!firstNoiseProfile) firstNoiseProfile = tags.noiseProfile;
        if (photometric == kPhotometricCfa && subFileType == 0) {
            if (!tags.noiseProfile) tags.noiseProfile = firstNoiseProfile;
            return tags;
        }
    }
    RawIfdTags none;
    none.noiseProfile = firstNoiseProfile;
    return none;
}

// The file's TIFF byte order, or false when it is no classic TIFF (a camera raw, a BigTIFF).
bool readTiffOrder(const void* bytes, std::size_t size, Bytes& file) {
    if (size < 8) return false;
    const uint8_t* b = static_cast<const uint8_t*>(bytes);
    if (b[0] == 'M' && b[1] == 'M') file.bigEndian = true;
    else if (!(b[0] == 'I' && b[1] == 'I')) return false;
    return file.u16(2) == 42;
}

struct GainMap {
    uint32_t top = 0, left = 0, bottom = 0, right = 0, plane = 0, rowPitch = 1, colPitch = 1;
    uint32_t pointsV = 0, pointsH = 0, mapPlanes = 0;
    double spacingV = 0, spacingH = 0, originV = 0, originH = 0;
    std::vector<float> gains;  // pointsV x pointsH x mapPlanes

    bool covers(int row, int col) const {
        const auto r = static_cast<uint32_t>(row), c = static_cast<uint32_t>(col);
        return r >= top && r < bottom && c >= left && c < right && (r - top) % rowPitch == 0 &&
               (c - left) % colPitch == 0;
    }
    // Bilinear between the map's points at the pixel's centre, held at the map's edges. The
    // points' positions are relative to the whole image (as the DNG SDK and RawTherapee read
    // them), not to the map's rectangle.
    double gainAt(int row, int col, const cv::Size& image) const {
        auto index = [](double relative, double origin, double spacing, uint32_t points) {
            if (points < 2) return 0.0;
            return std::clamp((relative - origin) / spacing, 0.0, static_cast<double>(points - 1));
        };
        const double v = index((row + 0.5) / image.height, originV, spacingV, pointsV);
        const double u = index((col + 0.5) / image.width, originH, spacingH, pointsH);
        const uint32_t i = std::min(static_cast<uint32_t>(v), pointsV > 1 ? pointsV - 2 : 0);
        const uint32_t j = std::min(static_cast<uint32_t>(u), pointsH > 1 ? pointsH - 2 : 0);
        const double tv = pointsV > 1 ? v - i : 0, tu = pointsH > 1 ? u - j : 0;
        auto at = [&](uint32_t a, uint32_t b) {
            return static_cast<double>(gains[(std::min(a, pointsV - 1) * pointsH + std::min(b, pointsH - 1)) * mapPlanes]);
        };
        return (1 - tv) * ((1 - tu) * at(i, j) + tu * at(i, j + 1)) + tv * ((1 - tu) * at(i + 1, j) + tu * at(i + 1, j + 1));
    }
};

// The GainMaps of an opcode list (big-endian whatever the file's order); throws
// std::out_of_range or std::invalid_argument with what is wrong.
std::vector<GainMap> parseGainMaps(const Bytes& file, std::size_t at, std::size_t length) {
    Bytes list = file;
    list.bigEndian = true;
    list.check(at, length);
    const std::size_t end = at + length;
    const uint32_t count = list.u32(at);
    if (count > 1024) throw std::invalid_argument("an opcode list of " + std::to_string(count) + " opcodes");
    std::size_t p = at + 4;
    std::vector<GainMap> maps;
    for (uint32_t k = 0; k < count; ++k) {
        if (p + 16 > end) throw std::out_of_range("the opcode list is cut short");
        const uint32_t id = list.u32(p), paramBytes = list.u32(p + 12);
        const std::size_t params = p + 16;
        if (paramBytes > end - params) throw std::out_of_range("the opcode list is cut short");
        p = params + paramBytes;
        if (id != kGainMapOpcode) continue;
        if (paramBytes < 76) throw std::invalid_argument("a GainMap of " + std::to_string(paramBytes) + " bytes");
        GainMap m;
        m.top = list.u32(params), m.left = list.u32(params + 4), m.bottom = list.u32(params + 8), m.right = list.u32(params + 12);
        m.plane = list.u32(params + 16);
        m.rowPitch = list.u32(params + 24), m.colPitch = list.u32(params + 28);
        m.pointsV = list.u32(params + 32), m.pointsH = list.u32(params + 36);
        m.spacingV = list.f64(params + 40), m.spacingH = list.f64(params + 48);
        m.originV = list.f64(params + 56), m.originH = list.f64(params + 64);
        m.mapPlanes = list.u32(params + 72);
        if (m.bottom <= m.top || m.right <= m.left || m.rowPitch == 0 || m.colPitch == 0)
            throw std::invalid_argument("a GainMap over an empty area or with a zero pitch");
        if (m.pointsV == 0 || m.pointsH == 0 || m.pointsV > 4096 || m.pointsH > 4096 || m.mapPlanes == 0 || m.mapPlanes > 4)
            throw std::invalid_argument("a GainMap of " + std::to_string(m.pointsH) + "x" + std::to_string(m.pointsV) +
                                        " points and " + std::to_string(m.mapPlanes) + " planes");
        for (double value : {m.spacingV, m.spacingH, m.originV, m.originH})
            if (!std::isfinite(value)) throw std::invalid_argument("a GainMap with a non-finite spacing or origin");
        if ((m.pointsV > 1 && !(m.spacingV > 0)) || (m.pointsH > 1 && !(m.spacingH > 0)))
            throw std::invalid_argument("a GainMap whose points do not advance");
        const std::size_t values = std::size_t{m.pointsV} * m.pointsH * m.mapPlanes;
        if (76 + 4 * values > paramBytes) throw std::out_of_range("a GainMap with fewer gains than points");
        m.gains.resize(values);
        for (std::size_t v = 0; v < values; ++v) {
            m.gains[v] = list.f32(params + 76 + 4 * v);
            if (!std::isfinite(m.gains[v]) || !(m.gains[v] > 0))
                throw std::invalid_argument("a GainMap holding the gain " + std::to_string(m.gains[v]));
        }
        if (m.plane == 0) maps.push_back(std::move(m));  // a CFA image has the one plane
    }
    return maps;
}

}  // namespace

DngGainMaps readDngGainMaps(const void* bytes, std::size_t size, const cv::Size& area, const BayerFormat& format,
                            const cv::Size& grid) {
    DngGainMaps result;
    Bytes file(bytes, size);
    std::pair<std::size_t, std::size_t> list{0, 0};
    try {
        if (!readTiffOrder(bytes, size, file)) return result;
        list = rawIfdTags(file).opcodeList2;
    } catch (const std::exception& e) {
        result.note = std::string("its TIFF structure cannot be searched for GainMaps (") + e.what() + ")";
        return result;
    }
    if (list.second == 0) return result;
    std::vector<GainMap> maps;
    try {
        maps = parseGainMaps(file, list.first, list.second);
    } catch (const std::exception& e) {
        result.note = std::string("its OpcodeList2 cannot be used (") + e.what() + ")";
        return result;
    }
    result.maps = static_cast<int>(maps.size());
    if (maps.empty()) return result;
    // No finer than 4x4 pixels a cell (a thumbnail-sized test image).
    const cv::Size cells(std::clamp(grid.width, 2, std::max(2, area.width / 4)),
                         std::clamp(grid.height, 2, std::max(2, area.height / 4)));
    LensShading shading;
    shading.imageSize = area;
    for (auto& gains : shading.gains) gains = cv::Mat::zeros(cells, CV_32FC1);
    for (int i = 0; i < cells.height; ++i)
        for (int j = 0; j < cells.width; ++j) {
            const double cy = (i + 0.5) * area.height / cells.height, cx = (j + 0.5) * area.width / cells.width;
            double sums[3] = {0, 0, 0};
            int counts[3] = {0, 0, 0};
            for (int py = 0; py < 2; ++py)
                for (int px = 0; px < 2; ++px) {
                    // The sample of this CFA position nearest the cell's centre.
                    const int row = std::clamp(2 * static_cast<int>(cy / 2) + py, 0, area.height - 1);
                    const int col = std::clamp(2 * static_cast<int>(cx / 2) + px, 0, area.width - 1);
                    double gain = 1;
                    for (const GainMap& m : maps)
                        if (m.covers(row, col)) gain *= m.gainAt(row, col, area);
                    const int c = static_cast<int>(format.colourAt(col, row));
                    sums[c] += gain, ++counts[c];
                }
            for (int c = 0; c < 3; ++c) shading.gains[c].at<float>(i, j) = static_cast<float>(sums[c] / counts[c]);
        }
    try {
        validateLensShading(shading);
    } catch (const std::invalid_argument& e) {
        result.note = std::string("its GainMaps give no usable table (") + e.what() + ")";
        return result;
    }
    result.shading = std::move(shading);
    return result;
}

DngNoiseProfile readDngNoiseProfile(const void* bytes, std::size_t size) {
    DngNoiseProfile result;
    Bytes file(bytes, size);
    try {
        if (!readTiffOrder(bytes, size, file)) return result;
        const std::optional<IfdEntry> entry = rawIfdTags(file).noiseProfile;
        if (!entry) return result;
        if (entry->type != 12 || entry->count == 0 || entry->count % 2 || entry->count > 8) {
            result.note = "its NoiseProfile is not 1 to 4 pairs of doubles (type " + std::to_string(entry->type) +
                          ", " + std::to_string(entry->count) + " values)";
            return result;
        }
        const uint32_t planes = entry->count / 2;
        NoiseParams mean;
        for (uint32_t p = 0; p < planes; ++p) {
            const double shot = file.f64(entry->valueAt + 16 * std::size_t{p}), read = file.f64(entry->valueAt + 16 * std::size_t{p} + 8);
            if (!std::isfinite(shot) || !std::isfinite(read) || shot < 0 || read < 0 || shot > 1 || read > 1) {
                result.note = "its NoiseProfile holds S=" + std::to_string(shot) + " O=" + std::to_string(read) +
                              ", not a noise model (finite, 0 to 1)";
                return result;
            }
            mean.a += shot / planes, mean.b += read / planes;
        }
        result.noise = mean;
    } catch (const std::exception& e) {
        result.note = std::string("its TIFF structure cannot be searched for a NoiseProfile (") + e.what() + ")";
    }
    return result;
}

}  // namespace stereoisp
