#include <cstring>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/closest.h"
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

// The options that may come before the command, and whether each takes a
// value: what to skip to find the command's name.
bool TakesValue(const std::string& option) {
  for (const char* o : {"--server", "--token-file", "--tls-ca", "--tls-server-name"}) {
    if (option == o) return true;
  }
  return false;
}

// An unknown command, as a user typed it ("simulat"), with the closest
// known one; OK when argv's command is known or there is none.
absl::Status CheckCommand(const CLI::App& app, int argc, const char* const* argv) {
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--") return absl::OkStatus();
    if (!arg.empty() && arg[0] == '-') {
      if (TakesValue(arg)) ++i;
      continue;
    }
    std::vector<std::string> names;
    for (const CLI::App* sub : app.get_subcommands([](const CLI::App*) { return true; })) {
      names.push_back(sub->get_name());
    }
    for (const std::string& name : names) {
      if (name == arg) return absl::OkStatus();
    }
    std::vector<absl::string_view> candidates(names.begin(), names.end());
    const std::string near = Closest(arg, candidates);
    return absl::InvalidArgumentError(absl::StrCat(
        "unknown command '", arg, "'",
        near.empty() ? absl::StrCat("; the commands are ", absl::StrJoin(names, ", "))
                     : absl::StrCat("; did you mean '", near, "'?")));
  }
  return absl::OkStatus();
}

}  // namespace

int RunCli(int argc, const char* const* argv, std::ostream& out, std::ostream& err) {
  CLI::App app{"clpsweep: chaos in the pseudoinverse control of redundant planar arms"};
  app.require_subcommand(1);
  app.set_version_flag("--version", absl::StrCat("clpsweep ", CLPSWEEP_VERSION, "\nengine ",
                                                 engine::EngineVersion()));
  Action action;
  AddEngineCommands(app, &action, out);
  AddServiceCommands(app, &action, out);
  AddRunCommand(app, &action, out);
  AddMapCommands(app, &action, out);
  if (absl::Status known = CheckCommand(app, argc, argv); !known.ok()) {
    err << "clpsweep: error: " << known.message() << " (see --help)\n";
    return 2;
  }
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
