#pragma once
// Drives Debian's headless Chromium through chromedriver (W3C WebDriver over HTTP) for the
// viewer's end-to-end test: open a page, run a script, take a screenshot. The JSON is small
// enough to handle with string searches.

#include <chrono>
#include <optional>
#include <regex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <httplib.h>
#include <opencv2/imgcodecs.hpp>

#include "process.h"

namespace stereoisp::fixtures {

inline std::vector<uchar> decodeBase64(const std::string& text) {
    std::vector<uchar> out;
    int value = 0, bits = -8;
    for (char c : text) {
        int digit = c >= 'A' && c <= 'Z' ? c - 'A' : c >= 'a' && c <= 'z' ? c - 'a' + 26 : c >= '0' && c <= '9' ? c - '0' + 52
                  : c == '+' ? 62 : c == '/' ? 63 : -1;
        if (digit < 0) continue;
        value = (value << 6) | digit;
        bits += 6;
        if (bits >= 0) {
            out.push_back(static_cast<uchar>((value >> bits) & 0xff));
            bits -= 8;
        }
    }
    return out;
}

inline std::string jsonEscaped(const std::string& text) {
    std::string out;
    for (char c : text) {
        if (c == '"' || c == '\\') out += '\\';
        if (c == '\n') out += "\\n";
        else out += c;
    }
    return out;
}

class Browser {
public:
    // Starts chromedriver on `port` and a headless Chromium session of `width` x `height`.
    Browser(const std::filesystem::path& logStem, int port, int width, int height)
        : driver_({"/usr/bin/chromedriver", "--port=" + std::to_string(port)}, logStem), client_("127.0.0.1", port) {
        client_.set_read_timeout(60, 0);
        const std::string capabilities =
            R"({"capabilities":{"alwaysMatch":{"browserName":"chrome","goog:chromeOptions":{"binary":"/usr/bin/chromium",)"
            R"("args":["--headless=new","--no-sandbox","--disable-gpu","--disable-dev-shm-usage","--window-size=)" +
            std::to_string(width) + "," + std::to_string(height) + R"("]}}}})";
        for (int i = 0; i < 100 && session_.empty(); ++i) {  // chromedriver takes a moment to listen
            if (auto response = client_.Post("/session", capabilities, "application/json")) {
                std::smatch id;
                if (std::regex_search(response->body, id, std::regex("\"sessionId\":\"([^\"]+)\""))) session_ = id[1];
                else throw std::runtime_error("chromedriver refused the session: " + response->body);
            } else {
                std::this_thread::sleep_for(std::chrono::milliseconds(100));
            }
        }
        if (session_.empty()) throw std::runtime_error("chromedriver did not answer");
    }
    ~Browser() {
        if (!session_.empty()) client_.Delete("/session/" + session_);
    }

    void open(const std::string& url) { call("/url", "{\"url\":\"" + jsonEscaped(url) + "\"}"); }
    // The script's return value as the JSON text WebDriver gives ("true", "12", "\"live\"").
    std::string run(const std::string& script) {
        const std::string body = call("/execute/sync", "{\"script\":\"" + jsonEscaped(script) + "\",\"args\":[]}");
        const auto start = body.find("\"value\":");
        if (start == std::string::npos) throw std::runtime_error("no value in " + body);
        std::string value = body.substr(start + 8);
        if (!value.empty() && value.back() == '}') value.pop_back();
        return value;
    }
    // Waits until `script` returns true, at most `timeout`.
    bool waitUntil(const std::string& script, std::chrono::seconds timeout) {
        const auto deadline = std::chrono::steady_clock::now() + timeout;
        while (std::chrono::steady_clock::now() < deadline) {
            if (run(script) == "true") return true;
            std::this_thread::sleep_for(std::chrono::milliseconds(100));
        }
        return false;
    }
    cv::Mat screenshot() {
        // Megabytes of base64: std::regex would recurse itself out of stack on it.
        const std::string body = get("/screenshot");
        const std::string key = "\"value\":\"";
        const auto start = body.find(key);
        const auto end = start == std::string::npos ? start : body.find('"', start + key.size());
        if (end == std::string::npos) throw std::runtime_error("no screenshot");
        return cv::imdecode(decodeBase64(body.substr(start + key.size(), end - start - key.size())), cv::IMREAD_COLOR);
    }

private:
    std::string call(const std::string& path, const std::string& body) {
        auto response = client_.Post("/session/" + session_ + path, body, "application/json");
        if (!response || response->status != 200)
            throw std::runtime_error("WebDriver " + path + " failed: " + (response ? response->body : "no answer"));
        return response->body;
    }
    std::string get(const std::string& path) {
        auto response = client_.Get("/session/" + session_ + path);
        if (!response || response->status != 200) throw std::runtime_error("WebDriver " + path + " failed");
        return response->body;
    }

    ChildProcess driver_;
    httplib::Client client_;
    std::string session_;
};

}  // namespace stereoisp::fixtures
