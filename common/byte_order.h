#pragma once
// Little-endian 32-bit fields of the project's file formats (recordings, weights files).

#include <cstdint>
#include <string>

namespace stereoisp {

inline void putU32(std::string& out, uint32_t value) {
    for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((value >> (8 * i)) & 0xff));
}

inline uint32_t getU32(const char* in) {
    uint32_t value = 0;
    for (int i = 0; i < 4; ++i) value |= static_cast<uint32_t>(static_cast<uint8_t>(in[i])) << (8 * i);
    return value;
}

}  // namespace stereoisp
