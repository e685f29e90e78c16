#include "client/run_ui.h"

#include <pthread.h>
#include <signal.h>

#include <condition_variable>
#include <cstdlib>
#include <iostream>
#include <mutex>
#include <thread>

#include "absl/strings/str_cat.h"
#include "server/http_api.h"
#include "server/metrics_http.h"

namespace clpsweep::client {
namespace {

// How long the printed address signs in: long enough to open it later in
// the run, and only once.
constexpr double kSecretTtlS = 24 * 3600;

class RunDashboardImpl : public RunDashboard {
 public:
  RunDashboardImpl(server::Coordinator* coordinator, server::Clock* clock,
                   const std::string& client_token)
      : dashboard_(coordinator, clock, {.client_token = client_token}) {
    sigemptyset(&signals_);
    sigaddset(&signals_, SIGINT);
    sigaddset(&signals_, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &signals_, &previous_);
    watcher_ = std::thread([this] { Watch(); });
  }

  ~RunDashboardImpl() override {
    bool wake = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      closing_ = true;
      wake = !signalled_;
    }
    // The watcher still waits in sigwait: a signal of its own ends it (the
    // thread exists until joined, so this cannot reach another).
    if (wake) pthread_kill(watcher_.native_handle(), SIGTERM);
    watcher_.join();
    http_.reset();
    pthread_sigmask(SIG_SETMASK, &previous_, nullptr);
  }

  absl::Status Serve(int port, std::ostream& out) {
    server::HttpListenOptions options;
    options.listen = absl::StrCat("127.0.0.1:", port);
    options.handler = [this](const server::HttpRequest& request) {
      return dashboard_.Handle(request);
    };
    absl::StatusOr<std::unique_ptr<server::MetricsHttpServer>> http = server::StartHttp(options);
    if (!http.ok()) return http.status();
    http_ = *std::move(http);
    out << "dashboard http://127.0.0.1:" << http_->port()
        << "/login?once=" << dashboard_.IssueLoginSecret(kSecretTtlS) << std::endl;
    return absl::OkStatus();
  }

  void ServeUntilInterrupted(std::ostream& out) override {
    std::unique_lock<std::mutex> lock(mutex_);
    ended_ = true;
    if (!signalled_) {
      out << "the sweep has ended; the dashboard serves until Ctrl-C" << std::endl;
    }
    woken_.wait(lock, [this] { return signalled_; });
  }

 private:
  void Watch() {
    int signal = 0;
    sigwait(&signals_, &signal);
    std::lock_guard<std::mutex> lock(mutex_);
    signalled_ = true;
    if (closing_) return;
    if (!ended_) {
      // Mid-sweep: what the signal would have done without --ui. The store
      // is crash-safe; the next run resumes from what it holds.
      std::cerr << "interrupted" << std::endl;
      std::_Exit(128 + signal);
    }
    woken_.notify_all();
  }

  server::Dashboard dashboard_;
  std::unique_ptr<server::MetricsHttpServer> http_;
  sigset_t signals_, previous_;
  std::thread watcher_;
  std::mutex mutex_;
  std::condition_variable woken_;
  bool ended_ = false, signalled_ = false, closing_ = false;
};

}  // namespace

absl::StatusOr<std::unique_ptr<RunDashboard>> RunDashboard::Start(
    server::Coordinator* coordinator, server::Clock* clock, const std::string& client_token,
    int port, std::ostream& out) {
  auto ui = std::make_unique<RunDashboardImpl>(coordinator, clock, client_token);
  if (absl::Status s = ui->Serve(port, out); !s.ok()) return s;
  return ui;
}

}  // namespace clpsweep::client
