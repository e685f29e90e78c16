// The clpsweep command line: each command group registers its subcommands on
// the CLI11 app and, when one is chosen, leaves the action to run in
// `*action`. Actions write results to `out` and report failure only through
// the returned Status, which main() prints as one line.
#ifndef CLPSWEEP_CLIENT_COMMANDS_H_
#define CLPSWEEP_CLIENT_COMMANDS_H_

#include <functional>
#include <ostream>
#include <string>

#include "CLI/CLI.hpp"
#include "absl/status/status.h"
#include "client/connection.h"

namespace clpsweep::client {

using Action = std::function<absl::Status()>;

// `simulate` and `analyze boxdim`: the engine on one point or on data from
// elsewhere, no server involved.
void AddEngineCommands(CLI::App& app, Action* action, std::ostream& out);

// submit, list, status, watch, cancel, surface, table, point, export, plot,
// refine: a coordinator given by --server or $CLPSWEEP_SERVER.
void AddServiceCommands(CLI::App& app, Action* action, std::ostream& out);

// run: a coordinator and a worker started in process (target clpsweep_run,
// the one client library that links the server and the worker).
void AddRunCommand(CLI::App& app, Action* action, std::ostream& out);

// The sweep a command takes, named by its options: a spec file (the
// positional argument) or --preset NAME, with --quick for the preset's quick
// variant; LoadSweepSpec (client/presets.h) reads it. `preset_note` ends the
// help of --preset.
void AddSweepSpecOptions(CLI::App* sub, std::string* spec_file, std::string* preset, bool* quick,
                         const std::string& preset_note);
// `map`: a regime map over two axes of a coordinator's sweep (client/map_sweep.h).
void AddMapCommands(CLI::App& app, Action* action, std::ostream& out);

// The flags that choose a coordinator (--server, --token-file, --tls-ca,
// --tls-server-name), on `sub`.
void AddConnectionFlags(CLI::App* sub, ConnectionOptions* connection);

// A validator of an int64 option's text, refusing values below `min`.
CLI::Validator Int64Text(int64_t min);

// Parses argv, runs the chosen command and returns the process exit code:
// 0 on success, 2 for a usage error, 1 for any other failure (its message on
// `err`, one line), a failed write or flush of `out` included.
int RunCli(int argc, const char* const* argv, std::ostream& out, std::ostream& err);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_COMMANDS_H_
