// main.cc: the `blendseg` executable; everything is in cli.cc.
#include <unistd.h>

#include <iostream>
#include <string>
#include <vector>

#include "cli.h"

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  const blendseg::client::CliStreams streams{std::cout, std::cerr,
                                             isatty(STDERR_FILENO) == 1};
  const int code = blendseg::client::RunCli(args, streams);
  std::cout.flush();
  return code;
}
