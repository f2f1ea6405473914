#include "common/curve_keys.h"

#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <sys/stat.h>

namespace stereoisp {

namespace {

std::string trim(const std::string& text) {
    const auto begin = text.find_first_not_of(" \t\r");
    if (begin == std::string::npos) return "";
    return text.substr(begin, text.find_last_not_of(" \t\r") - begin + 1);
}

bool isZ85Key(const std::string& key) {
    if (key.size() != 40) return false;
    uint8_t decoded[32];
    return zmq_z85_decode(decoded, key.c_str()) != nullptr;
}

// Calls `onEntry(name, value, lineNumber)` for each "name = value" (or bare value) line.
template <typename OnEntry>
void readKeyLines(const std::string& path, OnEntry onEntry) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) throw std::runtime_error("cannot read key file " + path + " (not a file)");
    if (std::filesystem::file_size(path, ec) > (1 << 20)) throw std::runtime_error("key file " + path + " is over 1 MiB");
    std::ifstream in(path);
    if (!in) throw std::runtime_error("cannot read key file " + path);
    std::string line;
    int number = 0;
    while (std::getline(in, line)) {
        ++number;
        line = trim(line);
        if (line.empty() || line[0] == '#') continue;  // Z85 itself holds '#' and '=': comments are whole lines
        const auto eq = line.find('=');
        const bool named = eq != std::string::npos && eq < 10 && line.size() - eq > 40;
        const std::string name = named ? trim(line.substr(0, eq)) : "public";
        const std::string value = named ? trim(line.substr(eq + 1)) : line;
        if (name != "public" && name != "secret")
            throw std::runtime_error(path + " line " + std::to_string(number) + ": unknown key '" + name + "'");
        if (!isZ85Key(value))
            throw std::runtime_error(path + " line " + std::to_string(number) + ": not a Z85 CURVE key (40 characters)");
        onEntry(name, value);
    }
}

}  // namespace

CurveKeyPair readCurveKeyFile(const std::string& path, bool needSecret) {
    CurveKeyPair keys;
    readKeyLines(path, [&](const std::string& name, const std::string& value) {
        (name == "public" ? keys.publicKey : keys.secretKey) = value;
    });
    if (needSecret && keys.secretKey.empty()) throw std::runtime_error(path + ": no 'secret = ' key (a .pub file?)");
    if (!keys.secretKey.empty()) {
        char derived[41];
        if (zmq_curve_public(derived, keys.secretKey.c_str()) != 0) throw std::runtime_error(path + ": bad secret key");
        if (keys.publicKey.empty()) keys.publicKey = derived;
        else if (keys.publicKey != derived)
            throw std::runtime_error(path + ": the public key does not belong to the secret key");
    }
    if (keys.publicKey.empty()) throw std::runtime_error(path + ": no key in the file");
    return keys;
}

std::vector<std::string> readCurveAllowedClients(const std::string& path) {
    std::vector<std::string> clients;
    readKeyLines(path, [&](const std::string& name, const std::string& value) {
        if (name == "secret") throw std::runtime_error(path + ": holds a secret key; list the clients' public keys only");
        clients.push_back(value);
    });
    if (clients.empty()) throw std::runtime_error(path + ": no client public keys");
    return clients;
}

CurveKeyPair generateCurveKeyPair() {
    char publicKey[41], secretKey[41];
    if (zmq_curve_keypair(publicKey, secretKey) != 0)
        throw std::runtime_error("this libzmq cannot make CURVE keys (built without libsodium?)");
    return {publicKey, secretKey};
}

void writeCurveKeyFiles(const std::string& path, const CurveKeyPair& keys) {
    const mode_t previous = ::umask(077);  // the secret is readable by its owner only
    {
        std::ofstream out(path, std::ios::trunc);
        out << "# stereoisp CURVE secret key: keep private\npublic = " << keys.publicKey << "\nsecret = " << keys.secretKey
            << "\n";
        if (!out.flush()) {
            ::umask(previous);
            throw std::runtime_error("cannot write key file " + path);
        }
    }
    ::umask(previous);
    ::chmod(path.c_str(), 0600);
    std::ofstream pub(path + ".pub", std::ios::trunc);
    pub << "# stereoisp CURVE public key\npublic = " << keys.publicKey << "\n";
    if (!pub.flush()) throw std::runtime_error("cannot write key file " + path + ".pub");
}

void applyCurveClient(zmq::socket_t& socket, const std::string& serverPublicKey, const CurveKeyPair& client) {
    socket.set(zmq::sockopt::curve_serverkey, serverPublicKey);
    socket.set(zmq::sockopt::curve_publickey, client.publicKey);
    socket.set(zmq::sockopt::curve_secretkey, client.secretKey);
}

}  // namespace stereoisp
