#include "tools/control_tools.h"

#include <cstdio>
#include <iostream>

#include "common/cli.h"
#include "common/curve_keys.h"
#include "daemon/control.h"

namespace stereoisp {

namespace {

void printStatus(const v1::DaemonStatus& status) {
    const v1::PipelineStats& stats = status.stats();
    std::printf("source:     %s (%s)\n", status.source().c_str(), status.source_state().c_str());
    std::printf("matcher:    %s\nrestorer:   %s%s%s\n", status.matcher().c_str(), status.restorer().c_str(),
                status.model().empty() ? "" : ", model ", status.model().c_str());
    std::printf("publishing: %s\nuptime:     %.1f s, %llu reloads\n", status.publish_endpoint().c_str(), status.uptime_s(),
                static_cast<unsigned long long>(status.reloads()));
    std::printf("stream:     %.1f fps, latency p50 %.1f ms p99 %.1f ms; %llu acquired, %llu published, %llu dropped, "
                "%llu failed\n",
                stats.fps(), stats.latency_p50_ms(), stats.latency_p99_ms(),
                static_cast<unsigned long long>(stats.pairs_acquired()),
                static_cast<unsigned long long>(stats.pairs_published()),
                static_cast<unsigned long long>(stats.pairs_dropped()), static_cast<unsigned long long>(stats.pairs_failed()));
    for (const auto& stage : stats.stages())
        std::printf("  %-8s p50 %7.2f ms  p99 %7.2f ms\n", stage.stage().c_str(), stage.p50_ms(), stage.p99_ms());
    if (stats.has_pair_skew())
        std::printf("pair skew:  |p50| %.0f us |p99| %.0f us\n", stats.pair_skew().p50_abs_us(), stats.pair_skew().p99_abs_us());
    for (const auto& camera : stats.cameras())
        std::printf("camera %s: %s, %llu frames\n", camera.name().c_str(), camera.state().c_str(),
                    static_cast<unsigned long long>(camera.frames()));
    if (status.recording())
        std::printf("recording:  %s, %llu pairs\n", status.recording_path().c_str(),
                    static_cast<unsigned long long>(status.pairs_recorded()));
    if (!status.recording_error().empty()) std::printf("recording stopped: %s\n", status.recording_error().c_str());
}

}  // namespace

CurveClientKeys curveClientKeys(const CommandLine& cli) {
    if (cli.has("curve-server-key") != cli.has("curve-key"))
        throw UsageError("--curve-server-key and --curve-key go together");
    CurveClientKeys keys;
    if (cli.has("curve-server-key")) {
        keys.serverPublicKey = readCurveKeyFile(cli.get("curve-server-key"), false).publicKey;
        keys.client = readCurveKeyFile(cli.get("curve-key"), true);
    }
    return keys;
}

int ctlCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp ctl ENDPOINT status | get | set KEY VALUE | record start FILE | record stop |\n"
                    "                      snapshot DIR\n\n"
                    "Talks to a running stereoispd's control endpoint (--control; under systemd\n"
                    "ipc:///run/stereoispd/control.ipc). `set` changes a live setting without stopping the stream\n"
                    "(`get` lists them); `snapshot` writes the next pair's RGB, disparity and raw pair into DIR\n"
                    "(a folder the daemon can write). Exits 1 when the daemon refuses, 2 when it cannot be reached.",
                    {{"timeout", "S", "wait at most S seconds for the reply (default 15)"},
                     {"curve-server-key", "FILE", "the daemon's public key (.pub) when it runs with CURVE"},
                     {"curve-key", "FILE", "this client's secret key file (`stereoisp keygen`)"}});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    const auto& words = cli.positional();
    if (words.size() < 2) throw UsageError("ctl needs ENDPOINT and a command (status, get, set, record, snapshot)");
    v1::ControlRequest request;
    request.set_schema_version(v1::SCHEMA_VERSION_1);
    const std::string& command = words[1];
    auto expect = [&](std::size_t count) {
        if (words.size() != count) throw UsageError("ctl " + command + ": wrong number of arguments");
    };
    if (command == "status") expect(2), request.mutable_status();
    else if (command == "get") expect(2), request.mutable_get();
    else if (command == "set") {
        expect(4);
        request.mutable_set()->set_key(words[2]);
        request.mutable_set()->set_value(words[3]);
    } else if (command == "record" && words.size() >= 3 && words[2] == "start") {
        expect(4);
        request.mutable_record_start()->set_path(words[3]);
    } else if (command == "record" && words.size() >= 3 && words[2] == "stop") {
        expect(3);
        request.mutable_record_stop();
    } else if (command == "snapshot") {
        expect(3);
        request.mutable_snapshot()->set_directory(words[2]);
    } else {
        throw UsageError("unknown ctl command '" + command + "' (status, get, set, record start|stop, snapshot)");
    }
    const CurveClientKeys curve = curveClientKeys(cli);
    const int timeoutMs = static_cast<int>(cli.getNumber("timeout", 15, 0.1, 3600) * 1000);
    const v1::ControlReply reply = sendControlRequest(words[0], request, timeoutMs, curve.serverPublicKey,
                                                      curve.serverPublicKey.empty() ? nullptr : &curve.client);
    if (!reply.ok()) {
        std::cerr << "stereoisp ctl: " << reply.error() << "\n";
        return 1;
    }
    if (reply.has_status()) printStatus(reply.status());
    for (const auto& setting : reply.settings())
        std::printf("%-16s %-40s %s\n", setting.key().c_str(), setting.value().c_str(), setting.live() ? "live" : "");
    for (const auto& file : reply.files()) std::printf("%s\n", file.c_str());
    if (!reply.message().empty()) std::printf("%s\n", reply.message().c_str());
    return 0;
}

int keygenCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp keygen FILE\n\n"
                    "Writes a CURVE key pair: FILE (secret, mode 0600: the daemon's --curve-secret or a client's\n"
                    "--curve-key) and FILE.pub (public: give it to the other side; the daemon's --curve-clients\n"
                    "file lists the clients' public keys).",
                    {});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    if (cli.positional().size() != 1) throw UsageError("keygen needs exactly one FILE");
    const CurveKeyPair keys = generateCurveKeyPair();
    writeCurveKeyFiles(cli.positional()[0], keys);
    std::printf("wrote %s (secret) and %s.pub (public %s)\n", cli.positional()[0].c_str(), cli.positional()[0].c_str(),
                keys.publicKey.c_str());
    return 0;
}

}  // namespace stereoisp
