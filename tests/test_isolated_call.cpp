// Work run in a child process: its result comes back whole, and its exceptions, crashes and
// hangs come back as errors that say which, while the calling process goes on.
#include <csignal>
#include <cstdlib>
#include <thread>

#include <gtest/gtest.h>

#include "common/isolated_call.h"

using namespace stereoisp;
using namespace std::chrono_literals;

namespace {

IsolatedCallError errorOf(const std::function<std::string()>& work, std::chrono::milliseconds limit = 10s) {
    try {
        runIsolated(work, limit);
    } catch (const IsolatedCallError& e) {
        return e;
    }
    return IsolatedCallError(IsolatedCallError::Kind::Failed, "no error");
}

}  // namespace

TEST(IsolatedCall, AResultLargerThanThePipeComesBackWhole) {
    std::string big(5 << 20, '\0');
    for (std::size_t i = 0; i < big.size(); ++i) big[i] = static_cast<char>(i * 2654435761u >> 24);
    EXPECT_EQ(runIsolated([&] { return big; }, 30s), big);
    EXPECT_EQ(runIsolated([] { return std::string(); }, 10s), "");
}

TEST(IsolatedCall, AnExceptionInTheWorkComesBackAsItsMessage) {
    const IsolatedCallError e = errorOf([]() -> std::string { throw std::runtime_error("file.dng: not raw"); });
    EXPECT_EQ(e.kind(), IsolatedCallError::Kind::Refused);
    EXPECT_STREQ(e.what(), "file.dng: not raw");
}

TEST(IsolatedCall, ACrashOrAnAbortIsNamedAndTheCallerGoesOn) {
    const IsolatedCallError aborted = errorOf([]() -> std::string { std::abort(); });
    EXPECT_EQ(aborted.kind(), IsolatedCallError::Kind::Crashed);
    EXPECT_NE(std::string(aborted.what()).find("SIGABRT"), std::string::npos) << aborted.what();
    const IsolatedCallError killed = errorOf([]() -> std::string {
        std::raise(SIGKILL);  // not SIGSEGV: AddressSanitizer catches that and exits 1
        return "unreachable";
    });
    EXPECT_EQ(killed.kind(), IsolatedCallError::Kind::Crashed);
    EXPECT_NE(std::string(killed.what()).find("SIGKILL"), std::string::npos) << killed.what();
    const IsolatedCallError exited = errorOf([]() -> std::string { std::_Exit(7); });
    EXPECT_EQ(exited.kind(), IsolatedCallError::Kind::Crashed);
    EXPECT_NE(std::string(exited.what()).find("status 7"), std::string::npos) << exited.what();
}

TEST(IsolatedCall, AHangIsKilledAtTheLimit) {
    const auto start = std::chrono::steady_clock::now();
    const IsolatedCallError e = errorOf(
        []() -> std::string {
            for (;;) std::this_thread::sleep_for(1s);
        },
        300ms);
    const auto took = std::chrono::steady_clock::now() - start;
    EXPECT_EQ(e.kind(), IsolatedCallError::Kind::TimedOut);
    EXPECT_NE(std::string(e.what()).find("within 0.3 s"), std::string::npos) << e.what();
    EXPECT_LT(took, 5s);  // killed, not waited for
}
