#include <iostream>

#include "client/commands.h"

int main(int argc, char** argv) {
  return clpsweep::client::RunCli(argc, argv, std::cout, std::cerr);
}
