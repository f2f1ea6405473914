#include "common/cli.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>

namespace stereoisp {

CommandLine::CommandLine(std::string usage, std::vector<OptionSpec> options)
    : usage_(std::move(usage)), options_(std::move(options)) {
    options_.push_back({"help", "", "show this help and exit"});
}

const OptionSpec* CommandLine::find(const std::string& name) const {
    for (const auto& option : options_)
        if (option.name == name) return &option;
    return nullptr;
}

void CommandLine::parse(int argc, const char* const* argv, int first) {
    for (int i = first; i < argc; ++i) {
        std::string arg = argv[i];
        if (arg == "-h") arg = "--help";
        if (arg.rfind("--", 0) != 0 || arg == "--") {
            positional_.push_back(arg);
            continue;
        }
        std::string name = arg.substr(2), value;
        bool inlineValue = false;
        if (const auto eq = name.find('='); eq != std::string::npos) {
            value = name.substr(eq + 1);
            name = name.substr(0, eq);
            inlineValue = true;
        }
        const OptionSpec* spec = find(name);
        if (!spec) throw UsageError("unknown option --" + name);
        if (spec->valueName.empty()) {
            if (inlineValue) throw UsageError("option --" + name + " takes no value");
            value = "true";
        } else if (!inlineValue) {
            if (i + 1 >= argc) throw UsageError("option --" + name + " needs a value (" + spec->valueName + ")");
            value = argv[++i];
        }
        values_[name] = value;
        fromCommandLine_[name] = true;
    }
}

bool CommandLine::parseOrShowHelp(int argc, const char* const* argv, int first, std::ostream& out) {
    parse(argc, argv, first);
    if (!has("help")) return true;
    out << helpText();
    return false;
}

void CommandLine::mergeFile(const std::string& path) {
    // A configuration is a small text file: refuse what cannot be one before reading it
    // (a folder reads as empty, /dev/zero never ends).
    constexpr std::uintmax_t kMaxBytes = 1 << 20;
    std::error_code ec;
    const auto status = std::filesystem::status(path, ec);
    if (ec || !std::filesystem::exists(status)) throw UsageError("cannot read config file " + path + " (not found)");
    if (!std::filesystem::is_regular_file(status)) throw UsageError("config file " + path + " is not a regular file");
    if (std::filesystem::file_size(path, ec) > kMaxBytes)
        throw UsageError("config file " + path + " is larger than 1 MiB: not a configuration");
    std::ifstream in(path, std::ios::binary);
    if (!in) throw UsageError("cannot read config file " + path);
    std::string line;
    int number = 0;
    while (std::getline(in, line)) {
        ++number;
        if (line.find('\0') != std::string::npos)
            throw UsageError(path + " line " + std::to_string(number) + ": holds a NUL byte (not a text file?)");
        if (const auto hash = line.find('#'); hash != std::string::npos) line.erase(hash);
        const auto trim = [](std::string text) {
            const auto begin = text.find_first_not_of(" \t\r");
            if (begin == std::string::npos) return std::string();
            return text.substr(begin, text.find_last_not_of(" \t\r") - begin + 1);
        };
        line = trim(line);
        if (line.empty()) continue;
        const auto eq = line.find('=');
        if (eq == std::string::npos)
            throw UsageError(path + " line " + std::to_string(number) + ": expected 'key = value'");
        const std::string key = trim(line.substr(0, eq)), value = trim(line.substr(eq + 1));
        const OptionSpec* spec = find(key);
        if (!spec || key == "help" || key == "config")
            throw UsageError(path + " line " + std::to_string(number) + ": unknown key '" + key + "'");
        if (fromCommandLine_.count(key)) continue;
        origin_[key] = path + " line " + std::to_string(number);
        if (spec->valueName.empty() && value != "true" && value != "false")
            throw UsageError(path + " line " + std::to_string(number) + ": '" + key + "' must be true or false");
        if (spec->valueName.empty() && value == "false") values_.erase(key);
        else values_[key] = value;
    }
}

std::string CommandLine::get(const std::string& name, const std::string& fallback) const {
    const auto it = values_.find(name);
    return it == values_.end() ? fallback : it->second;
}

double CommandLine::getNumber(const std::string& name, double fallback, double min, double max) const {
    if (!has(name)) return fallback;
    const std::string text = get(name);
    char* end = nullptr;
    errno = 0;
    const double value = std::strtod(text.c_str(), &end);
    if (!isPlainDecimal(text) || *end != '\0' || errno || !std::isfinite(value) || value < min || value > max)
        throw error(name, "--" + name + " must be a number from " + std::to_string(min) + " to " +
                         std::to_string(max) + ", got '" + text + "'");
    return value;
}

long CommandLine::getInteger(const std::string& name, long fallback, long min, long max) const {
    if (!has(name)) return fallback;
    const std::string text = get(name);
    char* end = nullptr;
    errno = 0;
    const long value = std::strtol(text.c_str(), &end, 10);
    if (text.empty() || text.find_first_not_of("+-0123456789") != std::string::npos || *end != '\0' || errno ||
        value < min || value > max)
        throw error(name, "--" + name + " must be a whole number from " + std::to_string(min) + " to " +
                         std::to_string(max) + ", got '" + text + "'");
    return value;
}

bool CommandLine::getBool(const std::string& name) const { return get(name) == "true"; }

void CommandLine::set(const std::string& name, const std::string& value) {
    const OptionSpec* spec = find(name);
    if (!spec || name == "help" || name == "config") throw UsageError("unknown option '" + name + "'");
    if (spec->valueName.empty() && value != "true" && value != "false")
        throw UsageError("'" + name + "' must be true or false");
    if (spec->valueName.empty() && value == "false") values_.erase(name);
    else values_[name] = value;
    origin_.erase(name);
}

UsageError CommandLine::error(const std::string& name, const std::string& message) const {
    const auto it = origin_.find(name);
    if (it == origin_.end()) return UsageError(message);
    return UsageError(it->second + ": key '" + name + "': " + message);
}

std::string CommandLine::helpText() const {
    std::string text = usage_ + "\n\nOptions:\n";
    for (const auto& option : options_) {
        std::string left = "  --" + option.name + (option.valueName.empty() ? "" : " " + option.valueName);
        if (left.size() < 30) left.resize(30, ' ');
        else left += "\n" + std::string(30, ' ');
        text += left + option.help + "\n";
    }
    return text;
}

}  // namespace stereoisp
