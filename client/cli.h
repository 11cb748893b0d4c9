// cli.h: the `blendseg` command line (subcommands segment, edit, info, health,
// sample, bench, load) as a function, so that tests can run it in-process.
#ifndef BLENDSEG_CLIENT_CLI_H_
#define BLENDSEG_CLIENT_CLI_H_

#include <ostream>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace blendseg::client {

// Exit codes of the CLI.
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;  // the server or a file operation failed
inline constexpr int kExitUsage = 2;    // bad command line (including --option)

// CliStreams are where the CLI writes: results and summaries to `out`,
// progress and errors to `err`. `err_is_terminal` selects the live progress
// bars (true) or one plain line per stage (false).
struct CliStreams {
  std::ostream& out;
  std::ostream& err;
  bool err_is_terminal = false;
};

// RunCli runs one command line; `args` are the arguments after the program
// name (e.g. {"segment", "part.ply", "--server", "127.0.0.1:50051", "--out",
// "out"}). It returns the process exit code: 0 on success, 1 when the
// request or a file operation failed (after printing one line
// "error: CODE: message" on err), 2 for a usage error (after printing
// "error: ..." and a pointer to the help). `health` returns 1 when the server
// is not SERVING.
int RunCli(const std::vector<std::string>& args, const CliStreams& streams);

// UsageText is the help text `blendseg help` prints.
std::string UsageText();

// FormatError is the one-line error report: "error: INVALID_ARGUMENT: mesh
// has no faces".
std::string FormatError(const absl::Status& status);

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_CLI_H_
