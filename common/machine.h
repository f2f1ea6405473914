#pragma once
// What a measured figure was measured on: CPU model and core count, for model cards and
// benchmark reports.

#include <string>

namespace stereoisp {

std::string machineDescription();  // e.g. "AMD EPYC, 2 cores"

}  // namespace stereoisp
