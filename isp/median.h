#pragma once
// The median of a set of samples, for the stages that judge a frame by its typical value.

#include <algorithm>
#include <cstddef>
#include <vector>

namespace stereoisp {

// The upper median of `values` (reordered in place); 0 for none.
inline float median(std::vector<float>& values) {
    if (values.empty()) return 0;
    const auto middle = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
    std::nth_element(values.begin(), middle, values.end());
    return *middle;
}

}  // namespace stereoisp
