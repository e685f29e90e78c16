// clpsweep_settle_rule: how well the settling transient's rule (engine/settle.h)
// tells the regimes apart over the fig4 range, measured against long runs.
//
// For each point (robot x r, rho and w0 fixed), the transient's per-cycle
// steps d_m are computed for --truth cycles (a fixed transient records the
// same steps a settling one would see up to its verdict). The truth is what
// the long run shows: the motion settles (d_m <= tolerance for settle_cycles
// cycles) within the default maximum, later but within --truth cycles, or
// not within --truth cycles. The rule's verdict is the SettleMonitor's on
// the same steps, stopped at the maximum. The tool prints, for each stall
// length asked for, the verdicts against the truth, the errors (CHAOTIC for
// a motion that settles; PERIODIC or UNSETTLED for one that never does), and
// the transient cycles the verdicts cost.
//
// Usage: clpsweep_settle_rule [--quick] [--robots 3,4] [--r-min 0.1]
//                             [--r-max 2.85] [--r-step 0.05] [--rho 0.1]
//                             [--truth 10000] [--stall 500,700,900]
//                             [--points]
//   --quick   a smoke run: 3R, 3 r values, truth of 3,000 cycles
//   --points  also one line per point (r, truth, settle cycle, verdicts)
#include <omp.h>

#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "engine/point.h"
#include "engine/posture.h"
#include "engine/settle.h"

namespace clpsweep {
namespace {

enum class Truth { kSettles, kSettlesLate, kNever };
const char* TruthName(Truth t) {
  return t == Truth::kSettles ? "settles" : t == Truth::kSettlesLate ? "settles late" : "never";
}

struct Point {
  int robot = 0;
  double r = 0;
  bool ok = false;  // reachable and not singular
  std::vector<double> steps;
  int settles_at = 0;  // the cycle of the truth's settling, 0: never
  Truth truth = Truth::kNever;
};

struct Verdict {
  engine::Regime regime = engine::Regime::kUnsettled;
  int cycles = 0;  // transient cycles the verdict costs
};

// The settling transient's verdict on the recorded steps, as RunTransient
// would give it: the monitor sees sections 1 .. max - 1.
Verdict Judge(const std::vector<double>& steps, const engine::TransientOptions& options) {
  engine::SettleMonitor monitor(options);
  const int last = std::min<int>(options.max_cycles - 1, static_cast<int>(steps.size()));
  for (int m = 1; m <= last; ++m) {
    const engine::SettleMonitor::Verdict v = monitor.Add(steps[m - 1]);
    if (v == engine::SettleMonitor::Verdict::kSettled) return {engine::Regime::kPeriodic, m + 1};
    if (v == engine::SettleMonitor::Verdict::kNotConverging) {
      return {engine::Regime::kChaotic, m + 1};
    }
  }
  return {engine::Regime::kUnsettled, options.max_cycles};
}

std::vector<double> List(const std::string& text) {
  std::vector<double> out;
  for (absl::string_view part : absl::StrSplit(text, ',')) {
    double v = 0;
    if (!absl::SimpleAtod(part, &v)) {
      std::cerr << "not a number: " << part << "\n";
      std::exit(2);
    }
    out.push_back(v);
  }
  return out;
}

}  // namespace
}  // namespace clpsweep

int main(int argc, char** argv) {
  using namespace clpsweep;
  std::vector<double> robots = {3, 4}, stalls = {500, 700, 900};
  double r_min = 0.1, r_max = 2.85, r_step = 0.05, rho = 0.1;
  int truth_cycles = 10000;
  bool per_point = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::cerr << arg << " needs a value\n";
        std::exit(2);
      }
      return argv[++i];
    };
    if (arg == "--quick") {
      robots = {3};
      r_min = 0.8;
      r_max = 1.4;
      r_step = 0.3;
      truth_cycles = 3000;
    } else if (arg == "--robots") {
      robots = List(next());
    } else if (arg == "--r-min") {
      r_min = List(next()).at(0);
    } else if (arg == "--r-max") {
      r_max = List(next()).at(0);
    } else if (arg == "--r-step") {
      r_step = List(next()).at(0);
    } else if (arg == "--rho") {
      rho = List(next()).at(0);
    } else if (arg == "--truth") {
      truth_cycles = static_cast<int>(List(next()).at(0));
    } else if (arg == "--stall") {
      stalls = List(next());
    } else if (arg == "--points") {
      per_point = true;
    } else {
      std::cerr << "usage: clpsweep_settle_rule [--quick] [--robots 3,4] [--r-min R] [--r-max R] "
                   "[--r-step R] [--rho RHO] [--truth CYCLES] [--stall 500,700,900] [--points]\n";
      return 2;
    }
  }
  const engine::TransientOptions defaults;
  if (!(r_step > 0) || r_max < r_min || truth_cycles < defaults.max_cycles) {
    std::cerr << "need r-step > 0, r-max >= r-min and a truth of at least the transient's "
              << defaults.max_cycles << " cycles\n";
    return 2;
  }
  std::vector<Point> points;
  for (double k : robots) {
    const int n = static_cast<int>(std::floor((r_max - r_min) / r_step + 1e-9)) + 1;
    for (int i = 0; i < n; ++i) {
      Point& p = points.emplace_back();
      p.robot = static_cast<int>(k);
      p.r = r_min + i * r_step;
    }
  }
  const double w0 = 3.0, dt = 0.001;
#pragma omp parallel for schedule(dynamic)
  for (size_t i = 0; i < points.size(); ++i) {
    Point& p = points[i];
    engine::TrajectoryRequest request;
    request.arm = engine::EqualArm(p.robot);
    request.reference = {p.r, rho, w0};
    request.dt = dt;
    if (!engine::CheckReachable(request.arm, p.r, rho).ok()) continue;
    absl::StatusOr<std::vector<double>> q0 =
        engine::ArcPosture(request.arm, request.reference.At(0));
    if (!q0.ok()) continue;
    request.q0 = *q0;
    absl::StatusOr<engine::Trajectory> run = engine::Trajectory::Start(request);
    if (!run.ok()) continue;
    engine::TransientOutcome t =
        engine::RunTransient(*run, w0, dt, engine::FixedTransient(truth_cycles), true);
    if (run->status() != engine::RunStatus::kOk) continue;
    p.ok = true;
    p.steps = std::move(t.steps);
    int below = 0;
    for (size_t m = 0; m < p.steps.size(); ++m) {
      below = p.steps[m] <= defaults.tolerance ? below + 1 : 0;
      if (below >= defaults.settle_cycles) {
        p.settles_at = static_cast<int>(m) + 1;
        break;
      }
    }
    p.truth = p.settles_at == 0                         ? Truth::kNever
              : p.settles_at <= defaults.max_cycles - 1 ? Truth::kSettles
                                                        : Truth::kSettlesLate;
  }

  std::cout << absl::StrFormat(
      "settle rule over r in [%g, %g] by %g m, rho = %g m, w0 = %g rad/s; truth from %d cycles; "
      "tolerance %g rad for %d cycles, at most %d cycles\n",
      r_min, r_max, r_step, rho, w0, truth_cycles, defaults.tolerance, defaults.settle_cycles,
      defaults.max_cycles);
  for (double stall : stalls) {
    engine::TransientOptions options;
    options.rule.stall_cycles = static_cast<int>(stall);
    for (double k : robots) {
      // counts[truth][verdict], and the cycles each verdict cost.
      std::map<std::pair<int, int>, int> counts;
      std::map<int, std::pair<long, int>> cost;  // regime -> (cycles, points)
      std::vector<std::string> errors;
      for (const Point& p : points) {
        if (p.robot != static_cast<int>(k) || !p.ok) continue;
        const Verdict v = Judge(p.steps, options);
        ++counts[{static_cast<int>(p.truth), static_cast<int>(v.regime)}];
        cost[static_cast<int>(v.regime)].first += v.cycles;
        ++cost[static_cast<int>(v.regime)].second;
        const bool false_chaos = v.regime == engine::Regime::kChaotic && p.truth != Truth::kNever;
        const bool missed = v.regime != engine::Regime::kChaotic && p.truth == Truth::kNever;
        if (false_chaos || missed) {
          errors.push_back(absl::StrFormat(
              "r=%.3g %s (%s)", p.r, engine::RegimeName(v.regime),
              p.settles_at > 0 ? absl::StrFormat("settles at %d", p.settles_at) : "never settles"));
        }
        if (per_point && stall == stalls.front()) {
          std::cout << absl::StrFormat("  %dR r=%.4f truth %-12s settles_at %5d verdict %s at %d\n",
                                       p.robot, p.r, TruthName(p.truth), p.settles_at,
                                       engine::RegimeName(v.regime), v.cycles);
        }
      }
      std::cout << absl::StrFormat("stall %g, %dR:", stall, static_cast<int>(k));
      for (Truth t : {Truth::kSettles, Truth::kSettlesLate, Truth::kNever}) {
        std::cout << absl::StrFormat(" | %s:", TruthName(t));
        for (engine::Regime r :
             {engine::Regime::kPeriodic, engine::Regime::kUnsettled, engine::Regime::kChaotic}) {
          std::cout << absl::StrFormat(" %s %d", engine::RegimeName(r),
                                       counts[{static_cast<int>(t), static_cast<int>(r)}]);
        }
      }
      std::cout << "\n  mean transient cycles:";
      for (const auto& [regime, c] : cost) {
        std::cout << absl::StrFormat(" %s %.0f (%d points)",
                                     engine::RegimeName(static_cast<engine::Regime>(regime)),
                                     static_cast<double>(c.first) / c.second, c.second);
      }
      std::cout << absl::StrFormat("\n  errors (%d): %s\n", errors.size(),
                                   errors.empty() ? "none" : absl::StrJoin(errors, "; "));
    }
  }
  return 0;
}
