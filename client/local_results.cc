#include "client/local_results.h"

#include <utility>

#include "engine/version.h"
#include "server/reads.h"
#include "server/store.h"

namespace clpsweep::client {
namespace {

class LocalResults : public ResultsSource {
 public:
  explicit LocalResults(std::unique_ptr<server::Store> store) : store_(std::move(store)) {}

  absl::Status GetSweep(const v1::GetSweepRequest& request,
                        v1::GetSweepResponse* response) override {
    return server::ReadSweep(*store_, request, response);
  }
  absl::Status ListSweeps(const v1::ListSweepsRequest& request,
                          v1::ListSweepsResponse* response) override {
    return server::ReadSweeps(*store_, request, response);
  }
  absl::Status GetSurface(const v1::GetSurfaceRequest& request,
                          v1::GetSurfaceResponse* response) override {
    return server::ReadSurface(*store_, request, response);
  }
  absl::Status GetFitTable(const v1::GetFitTableRequest& request,
                           v1::GetFitTableResponse* response) override {
    return server::ReadFitTable(*store_, request, response);
  }
  absl::Status GetPoint(const v1::GetPointRequest& request,
                        v1::GetPointResponse* response) override {
    return server::ReadPoint(*store_, request, response);
  }
  absl::Status ExportSweep(
      const v1::ExportSweepRequest& request,
      const std::function<absl::Status(const v1::ExportSweepResponse&)>& each) override {
    return server::ReadExport(*store_, request, each);
  }
  absl::Status GetStats(v1::GetStatsResponse* response) override {
    absl::StatusOr<server::StoreStats> counts = store_->Stats();
    if (!counts.ok()) return counts.status();
    server::CoordinatorStats stats;
    stats.store = *counts;
    stats.engine_version = std::string(engine::EngineVersion());
    server::StatsToProto(stats, response);
    return absl::OkStatus();
  }
  bool HasCoordinator() const override { return false; }

 private:
  std::unique_ptr<server::Store> store_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<ResultsSource>> OpenDatabase(const std::string& path) {
  absl::StatusOr<std::unique_ptr<server::Store>> store = server::OpenSqliteStoreReadOnly(path);
  if (!store.ok()) return store.status();
  return std::make_unique<LocalResults>(*std::move(store));
}

}  // namespace clpsweep::client
