#pragma once
// A small command-line parser shared by stereoispd and stereoisp: long options only
// ("--name value", "--name=value", flags), positional arguments, generated --help text,
// and errors that name the offending argument.

#include <map>
#include <ostream>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace stereoisp {

class UsageError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

// "640x480" (or COLSxROWS): two whole numbers and nothing else. False when `text` is not that.
inline bool parseWxH(const std::string& text, unsigned& width, unsigned& height) {
    const auto x = text.find('x');
    if (x == std::string::npos || x == 0 || x + 1 == text.size() || text.size() > 20) return false;
    for (std::size_t i = 0; i < text.size(); ++i)
        if (i != x && (text[i] < '0' || text[i] > '9')) return false;
    width = static_cast<unsigned>(std::stoul(text.substr(0, x)));
    height = static_cast<unsigned>(std::stoul(text.substr(x + 1)));
    return true;
}

// A number as people write them: optional sign, digits, optional fraction and exponent.
// strtod alone also takes "0x10", "inf" and "nan", which no option means.
inline bool isPlainDecimal(const std::string& text) {
    std::size_t i = 0, digits = 0;
    if (i < text.size() && (text[i] == '+' || text[i] == '-')) ++i;
    while (i < text.size() && text[i] >= '0' && text[i] <= '9') ++i, ++digits;
    if (i < text.size() && text[i] == '.') {
        ++i;
        while (i < text.size() && text[i] >= '0' && text[i] <= '9') ++i, ++digits;
    }
    if (digits == 0) return false;
    if (i < text.size() && (text[i] == 'e' || text[i] == 'E')) {
        ++i;
        if (i < text.size() && (text[i] == '+' || text[i] == '-')) ++i;
        std::size_t exponent = 0;
        while (i < text.size() && text[i] >= '0' && text[i] <= '9') ++i, ++exponent;
        if (exponent == 0) return false;
    }
    return i == text.size();
}

struct OptionSpec {
    std::string name;       // without the leading dashes
    std::string valueName;  // empty for a flag
    std::string help;
};

class CommandLine {
public:
    CommandLine(std::string usage, std::vector<OptionSpec> options);

    // Throws UsageError on an unknown option or a missing value.
    void parse(int argc, const char* const* argv, int first = 1);
    // parse(), then --help: prints the help to `out` and returns false (the caller exits 0).
    bool parseOrShowHelp(int argc, const char* const* argv, int first, std::ostream& out);
    // Adds "key = value" lines (# comments) from a file; options from the command line win.
    void mergeFile(const std::string& path);

    bool has(const std::string& name) const { return values_.count(name) > 0; }
    std::string get(const std::string& name, const std::string& fallback = "") const;
    double getNumber(const std::string& name, double fallback, double min, double max) const;
    long getInteger(const std::string& name, long fallback, long min, long max) const;
    bool getBool(const std::string& name) const;
    const std::vector<std::string>& positional() const { return positional_; }
    const std::map<std::string, std::string>& values() const { return values_; }
    // Sets one option as the command line would (a flag takes "true" or "false"); throws
    // UsageError for an unknown option.
    void set(const std::string& name, const std::string& value);
    void unset(const std::string& name) { values_.erase(name); origin_.erase(name); }
    const std::vector<OptionSpec>& options() const { return options_; }
    // An error about option `name`'s value, naming the config file and line it came from.
    UsageError error(const std::string& name, const std::string& message) const;
    std::string helpText() const;

private:
    const OptionSpec* find(const std::string& name) const;
    std::string usage_;
    std::vector<OptionSpec> options_;
    std::map<std::string, std::string> values_;
    std::map<std::string, bool> fromCommandLine_;
    std::map<std::string, std::string> origin_;  // "FILE line N" for values from a config file
    std::vector<std::string> positional_;
};

}  // namespace stereoisp
