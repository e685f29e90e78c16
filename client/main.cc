#include <unistd.h>

#include <iostream>

#include "client/commands.h"
#include "client/output.h"

int main(int argc, char** argv) {
  clpsweep::client::FdOutputBuffer buffer(STDOUT_FILENO);
  std::ostream out(&buffer);
  return clpsweep::client::RunCli(argc, argv, out, std::cerr);
}
