// stereoisp: the developer's tool. Subcommands:
//   synth  RGB stereo folders -> raw pair recording (PROTOCOL.md section 1)
//   sub    subscribe to a running stereoispd and write what arrives
//   info   print and validate a recording
// Every subcommand has --help; errors print one line and exit non-zero.

#include <cstdio>
#include <iostream>
#include <map>

#include "clients/subscriber.h"
#include "common/allocator.h"
#include "common/cli.h"
#include "replay/recording.h"
#include "tools/synth.h"

using namespace stereoisp;

namespace {

constexpr const char* kUsage =
    "stereoisp: tools for the StereoISP daemon\n\n"
    "usage: stereoisp COMMAND [options]   (stereoisp COMMAND --help for details)\n\n"
    "commands:\n"
    "  synth INPUT_DIR --out FILE   synthesise a raw pair recording from RGB stereo data\n"
    "  sub ENDPOINT --out DIR       write RGB + disparity published by stereoispd\n"
    "  info FILE                    print and validate a recording\n";

int synthCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp synth INPUT_DIR --out FILE [--condition P10|P100|G10|clean] [--cfa RGGB] [--seed N]\n\n"
                    "Reads every stereo scene under INPUT_DIR (Middlebury 2014/2003, KITTI 2015/2012, FlyingThings3D\n"
                    "layouts), mosaics and adds noise per PROTOCOL.md section 1, and writes one record per scene\n"
                    "with the clean left image and ground-truth disparity alongside.",
                    {{"out", "FILE", "recording to write (.sisp)"},
                     {"condition", "COND", "P10 (default), P100, G10, clean, or P<photons> / G<sigma*255>"},
                     {"cfa", "ORDER", "RGGB (default), BGGR, GRBG, GBRG"},
                     {"seed", "N", "noise seed; record i uses N + i (default 1000, as PROTOCOL's evaluation)"},
                     {"bit-depth", "BITS", "sample bit depth, 10..16 (default 12)"},
                     {"crop", "WxH", "centre-crop every scene to this size (default: the largest all share)"},
                     {"repeat", "N", "records per scene, each with a new noise draw (default 1)"},
                     {"fps", "F", "frame rate of the recorded timestamps (default 10)"},
                     {"no-truth", "", "do not store the clean image and the ground-truth disparity"}});
    cli.parse(argc, argv, 2);
    if (cli.has("help")) {
        std::cout << cli.helpText();
        return 0;
    }
    if (cli.positional().size() != 1) throw UsageError("synth needs exactly one INPUT_DIR");
    SynthOptions options;
    options.input = cli.positional()[0];
    options.output = cli.get("out");
    if (options.output.empty()) throw UsageError("synth needs --out FILE");
    if (cli.has("condition")) {
        const auto condition = NoiseCondition::parse(cli.get("condition"));
        if (!condition) throw UsageError("unknown condition '" + cli.get("condition") + "' (P10, P100, G10, clean)");
        options.condition = *condition;
    }
    const auto cfa = BayerFormat::orderFromString(cli.get("cfa", "RGGB"));
    if (!cfa) throw UsageError("unknown CFA '" + cli.get("cfa") + "' (RGGB, BGGR, GRBG, GBRG)");
    options.cfa = *cfa;
    options.seed = static_cast<uint64_t>(cli.getInteger("seed", 1000, 0, INT64_MAX));
    options.bitDepth = static_cast<unsigned>(cli.getInteger("bit-depth", 12, 10, 16));
    options.blackLevel = 1u << (options.bitDepth - 4);
    options.repeat = static_cast<unsigned>(cli.getInteger("repeat", 1, 1, 100000));
    options.fps = cli.getNumber("fps", 10, 0.01, 10000);
    options.truth = !cli.has("no-truth");
    if (cli.has("crop")) {
        unsigned w = 0, h = 0;
        char extra = 0;
        if (std::sscanf(cli.get("crop").c_str(), "%ux%u%c", &w, &h, &extra) != 2 || w < 16 || h < 16)
            throw UsageError("--crop must be WxH (at least 16x16), got '" + cli.get("crop") + "'");
        options.cropWidth = w;
        options.cropHeight = h;
    }
    const std::size_t written = synthesiseRecording(options, true);
    std::cout << "wrote " << written << " record(s) to " << options.output << "\n";
    return 0;
}

int subCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp sub ENDPOINT --out DIR [--count N] [--timeout S]\n\n"
                    "Subscribes to stereoispd at ENDPOINT and writes rgb_NNNNNN.png, disparity_NNNNNN.png (16-bit,\n"
                    "value = disparity * 256, 0 = invalid) and disparity_NNNNNN_color.png. Ends at the stream's end,\n"
                    "after N frames, or after S seconds without a message.",
                    {{"out", "DIR", "folder for the images (created)"},
                     {"count", "N", "stop after N frames (default: until the stream ends)"},
                     {"timeout", "S", "give up after S seconds without a message (default 10)"}});
    cli.parse(argc, argv, 2);
    if (cli.has("help")) {
        std::cout << cli.helpText();
        return 0;
    }
    if (cli.positional().size() != 1) throw UsageError("sub needs exactly one ENDPOINT");
    SubscribeOptions options;
    options.endpoint = cli.positional()[0];
    options.outDir = cli.get("out");
    if (options.outDir.empty()) throw UsageError("sub needs --out DIR");
    options.count = cli.getInteger("count", 0, 0, INT32_MAX);
    options.timeoutS = cli.getNumber("timeout", 10, 0.01, 86400);
    return runSubscriber(options, std::cout);
}

int infoCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp info FILE\n\n"
                    "Prints a recording's header and record count and checks every record. Exits 1 when the\n"
                    "file is damaged (the intact records are still listed), 2 when it cannot be read at all.",
                    {});
    cli.parse(argc, argv, 2);
    if (cli.has("help")) {
        std::cout << cli.helpText();
        return 0;
    }
    if (cli.positional().size() != 1) throw UsageError("info needs exactly one FILE");
    RecordingReader reader(cli.positional()[0]);
    const auto& h = reader.header();
    const SensorInfo& sensor = reader.sensor();
    std::cout << "file:        " << reader.path().string() << " (" << reader.fileSize() << " bytes)\n"
              << "sensor:      " << h.width() << "x" << h.height() << " " << sensor.format.toString() << ", black "
              << h.black_level() << ", white " << h.white_level() << "\n"
              << "noise:       a=" << h.noise().a() << " b=" << h.noise().b()
              << (h.condition().empty() ? "" : " (condition " + h.condition() + ")") << "\n";
    if (h.calibration().max_disparity() > 0)
        std::cout << "disparity:   up to " << h.calibration().max_disparity() << " px\n";
    if (!h.provenance().empty()) std::cout << "provenance:  " << h.provenance() << "\n";
    std::cout << "records:     " << reader.size() << "\n";
    if (reader.size() > 0) {
        const auto first = reader.readRecord(0), last = reader.readRecord(reader.size() - 1);
        const double span = static_cast<double>(last.primary_time().monotonic_ns() - first.primary_time().monotonic_ns()) / 1e9;
        std::cout << "duration:    " << span << " s";
        if (reader.size() > 1 && span > 0) std::cout << " (" << static_cast<double>(reader.size() - 1) / span << " fps)";
        std::cout << "\nground truth: " << (first.has_truth() ? "clean left image and disparity" : "none") << "\n";
    }
    if (!reader.damage().empty()) {
        std::cout << "damage:\n" << reader.damageSummary();
        std::cerr << "stereoisp info: " << reader.path().string() << " is damaged: " << reader.damage().size()
                  << " damaged span(s), " << reader.size() << " intact record(s)\n";
        return 1;
    }
    std::cout << "status:      ok\n";
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    keepFreedFrameBuffers();
    if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "help") {
        std::cout << kUsage;
        return argc < 2 ? 2 : 0;
    }
    const std::map<std::string, int (*)(int, char**)> commands{
        {"synth", synthCommand}, {"sub", subCommand}, {"info", infoCommand}};
    const auto command = commands.find(argv[1]);
    if (command == commands.end()) {
        std::cerr << "stereoisp: unknown command '" << argv[1] << "' (synth, sub, info; see --help)\n";
        return 2;
    }
    try {
        return command->second(argc, argv);
    } catch (const UsageError& e) {
        std::cerr << "stereoisp " << argv[1] << ": " << e.what() << " (see stereoisp " << argv[1] << " --help)\n";
        return 2;
    } catch (const std::exception& e) {
        std::cerr << "stereoisp " << argv[1] << ": " << e.what() << "\n";
        return 2;
    }
}
