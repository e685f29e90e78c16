#include <string>

#include "client/commands.h"
#include "engine/version.h"

namespace clpsweep::client {

int RunCli(int argc, const char* const* argv, std::ostream& out, std::ostream& err) {
  CLI::App app{"clpsweep: chaos in the pseudoinverse control of redundant planar arms"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string(engine::EngineVersion()));
  Action action;
  AddEngineCommands(app, &action, out);
  AddServiceCommands(app, &action, out);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    out << app.help();  // the help of the chosen subcommand, if any
    return 0;
  } catch (const CLI::CallForAllHelp&) {
    out << app.help("", CLI::AppFormatMode::All);
    return 0;
  } catch (const CLI::CallForVersion& e) {
    out << e.what() << "\n";
    return 0;
  } catch (const CLI::ParseError& e) {
    err << "clpsweep: error: " << e.what() << " (see --help)\n";
    return 2;
  }
  if (!action) {
    err << "clpsweep: error: no command given (see --help)\n";
    return 2;
  }
  const absl::Status status = action();
  if (!status.ok()) {
    err << "clpsweep: error: " << status.message() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace clpsweep::client
