#pragma once
// ZeroMQ CURVE keys as files, shared by the daemon (server), its clients and `stereoisp keygen`.
//
// A key file holds "public = Z85" and, for a secret key file, "secret = Z85" (40 characters
// each; lines starting with # are comments); an allowed-clients file holds one "public = Z85" line (or a bare
// Z85 key) per client, e.g. the clients' .pub files concatenated.

#include <string>
#include <vector>

#include <zmq.hpp>

namespace stereoisp {

struct CurveKeyPair {
    std::string publicKey;  // Z85, 40 characters
    std::string secretKey;  // Z85, 40 characters; empty when read from a .pub file
};

// Throws std::runtime_error naming the file and line for anything that is not a key.
CurveKeyPair readCurveKeyFile(const std::string& path, bool needSecret);
std::vector<std::string> readCurveAllowedClients(const std::string& path);
CurveKeyPair generateCurveKeyPair();
// Writes PATH (secret, mode 0600) and PATH.pub; throws naming the file that could not be written.
void writeCurveKeyFiles(const std::string& path, const CurveKeyPair& keys);

// The client side: `socket` authenticates the server by its public key and itself by `client`.
void applyCurveClient(zmq::socket_t& socket, const std::string& serverPublicKey, const CurveKeyPair& client);

}  // namespace stereoisp
