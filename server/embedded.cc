#include "server/embedded.h"

#include "absl/strings/str_cat.h"
#include "common/log.h"

namespace clpsweep::server {

absl::StatusOr<std::unique_ptr<EmbeddedCoordinator>> EmbeddedCoordinator::Start(
    const EmbeddedOptions& options) {
  std::unique_ptr<EmbeddedCoordinator> embedded(new EmbeddedCoordinator());
  StoreOptions store_options = options.store;
  if (!store_options.on_migrate) {
    // Said before the wait, which is long for a large file.
    store_options.on_migrate = [db = options.db](int64_t from, int64_t to) {
      LogInfo("database ", db, ": schema version ", from, ", migrating it to version ", to,
              " (a large file takes a while)");
    };
  }
  absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStore(options.db, store_options);
  if (!store.ok()) return store.status();
  embedded->store_ = *std::move(store);
  embedded->coordinator_ =
      std::make_unique<Coordinator>(embedded->store_.get(), &embedded->clock_, options.coordinator);
  if (absl::Status s = embedded->coordinator_->ResumeWriting(); !s.ok()) return s;
  absl::StatusOr<std::unique_ptr<RunningServer>> server =
      StartServer(embedded->coordinator_.get(), options.server);
  if (!server.ok()) return server.status();
  embedded->server_ = *std::move(server);
  return embedded;
}

EmbeddedCoordinator::~EmbeddedCoordinator() {
  // The server first (its own destructor gives running calls 1 s, unless
  // Shutdown came before): no call reaches the coordinator or the store after.
  server_.reset();
  coordinator_.reset();
  store_.reset();
}

std::string EmbeddedCoordinator::loopback_address() const {
  return absl::StrCat("127.0.0.1:", port());
}

}  // namespace clpsweep::server
