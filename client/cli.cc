#include <cstring>
#include <string>

#include "absl/strings/str_cat.h"
#include "client/commands.h"
#include "client/output.h"
#include "engine/version.h"

namespace clpsweep::client {
namespace {

// Flushes `out`: an output that could not be written in whole (a full disk,
// a closed pipe) is an error like any other, never an exit code of 0.
absl::Status FlushOutput(std::ostream& out) {
  out.flush();
  if (!out.fail()) return absl::OkStatus();
  const auto* fd = dynamic_cast<const FdOutputBuffer*>(out.rdbuf());
  const int error = fd != nullptr ? fd->error() : 0;
  return absl::UnavailableError(absl::StrCat("cannot write the output", error != 0 ? ": " : "",
                                             error != 0 ? std::strerror(error) : ""));
}

// The exit code of a command that ran: 0 when it and the writing of its
// output succeeded, else 1 with the first failure on `err`, one line.
int Exit(absl::Status status, std::ostream& out, std::ostream& err) {
  if (absl::Status flushed = FlushOutput(out); status.ok()) status = flushed;
  if (status.ok()) return 0;
  err << "clpsweep: error: " << status.message() << "\n";
  return 1;
}

}  // namespace

int RunCli(int argc, const char* const* argv, std::ostream& out, std::ostream& err) {
  CLI::App app{"clpsweep: chaos in the pseudoinverse control of redundant planar arms"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string(engine::EngineVersion()));
  Action action;
  AddEngineCommands(app, &action, out);
  AddServiceCommands(app, &action, out);
  AddRunCommand(app, &action, out);
  AddMapCommands(app, &action, out);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    out << app.help();  // the help of the chosen subcommand, if any
    return Exit(absl::OkStatus(), out, err);
  } catch (const CLI::CallForAllHelp&) {
    out << app.help("", CLI::AppFormatMode::All);
    return Exit(absl::OkStatus(), out, err);
  } catch (const CLI::CallForVersion& e) {
    out << e.what() << "\n";
    return Exit(absl::OkStatus(), out, err);
  } catch (const CLI::ParseError& e) {
    err << "clpsweep: error: " << e.what() << " (see --help)\n";
    return 2;
  }
  if (!action) {
    err << "clpsweep: error: no command given (see --help)\n";
    return 2;
  }
  return Exit(action(), out, err);
}

}  // namespace clpsweep::client
