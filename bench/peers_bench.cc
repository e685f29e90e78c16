// Peers and floors: what the CLP step and box counting cost next to other
// ways of computing the same thing, and next to the least that any way can
// cost.
//
//   BM_Step/<impl>/<k>     ns per CLP step of a planar kR arm, k = 3, 4, 16
//     clpsweep             the engine's Simulate() with every step in the
//                          analysis window, as engine_bench measures it
//     clpsweep_transient   the same run with every step in the transient (no
//                          window statistics): the bare step, which is what
//                          the peers below compute
//     clpsweep_recorded    the window run that also keeps q, as RunPoint asks
//     kdl                  Orocos KDL: ChainFkSolverPos_recursive for f(q),
//                          ChainIkSolverVel_wdls for J# v; for k < 6, where
//                          that class fails, the same computation from KDL's
//                          parts (only when KDL was found at configure time)
//     kdl_parts            that computation for k = 16 too, beside the class
//     eigen_generic        dynamic-size Eigen: kinematics in plain loops and a
//                          CompleteOrthogonalDecomposition of J
//   BM_Floor/<kind>/<k>    the trigonometry of one step alone: k + 1 sincos
//     sincos               inputs known in advance: the throughput floor
//     sincos_chained       each step's angles wait on the previous step's
//                          results, as in the CLP recursion: the latency floor
//   BM_BoxCount/<method>   ns per sample of a 10^6-sample phase plane, j = 2..10
//     exact_traversal      the engine's BoxCounter, polyline mode (docs/MODEL.md section 4)
//     point_bitmap         the engine's BoxCounter, point mode
//     point_sort           plain point binning: sort and deduplicate the
//                          Morton keys of the sample cells
//
// Every step case runs the same task from the same posture: the arm of
// EqualArm(k) (l_T = 3 m, so unit links for the 3R arm), the circle r = 1 m,
// rho = 0.1 m, w0 = 3 rad/s, dt = 1 ms, the arc posture of docs/MODEL.md section 2, and
// the CLP law of docs/MODEL.md section 3, q_{n+1} = q_n + J#(q_n) (x_ref(t_{n+1}) -
// f(q_n)); the peers write it in velocity form, qd = J# v with
// v = (x_ref(t_{n+1}) - f(q_n)) / dt and q_{n+1} = q_n + qd dt. Each timed
// iteration runs kStepsPerIteration steps from q0.
//
// Trigonometry per step: evaluated with the library, a step takes std::cos
// and std::sin of each of the k absolute angles th_j, which the compiler
// fuses into one sincos call each, and of the reference phase w0 t_{n+1}:
// k + 1 sincos calls, nothing else transcendental (the window statistics
// add three square roots). The floor cases make exactly those k + 1 calls
// per step, on angles from a real run. The engine's step carries its cos
// and sin from step to step instead (engine/simulate.cc) and calls the
// library once every 64 steps, so it can run below this floor.
//
// Before anything is timed, the peers' joint velocities are compared with
// the engine's on a recorded trajectory; a peer that differs by more than
// kCheckTolerance stops the program with a message. After the runs the
// ratios and the project's goals are printed on stderr.
//
// For a smoke test: --benchmark_min_time=0.01 runs every case in a few
// seconds. For figures to quote: --benchmark_min_time=0.5
// --benchmark_repetitions=5 --benchmark_enable_random_interleaving=true
// (the summary then uses each case's fastest repetition), pinned to one core
// with taskset.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

#include "Eigen/Core"
#include "Eigen/QR"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/types/span.h"
#include "engine/arm.h"
#include "engine/boxdim.h"
#include "engine/posture.h"
#include "engine/simulate.h"

#ifdef CLPSWEEP_HAVE_KDL
#include "kdl/chain.hpp"
#include "kdl/chainfksolverpos_recursive.hpp"
#include "kdl/chainiksolvervel_wdls.hpp"
#include "kdl/chainjnttojacsolver.hpp"
#include "kdl/config.h"
#include "kdl/frames.hpp"
#include "kdl/jacobian.hpp"
#include "kdl/jntarray.hpp"
#include "kdl/utilities/svd_eigen_HH.hpp"
#endif

namespace clpsweep::engine {
namespace {

constexpr int kArms[] = {3, 4, 16};
constexpr int64_t kStepsPerIteration = 20000;  // 20 s of motion, about 9.5 circles
constexpr double kDt = 0.001;                  // s
constexpr double kW0 = 3.0;                    // rad/s
const CircleReference kReference{1.0, 0.1, kW0};

// Largest |qd_peer - qd_engine| accepted by the start-up check, rad/s, and
// the number of consecutive recorded samples it compares.
constexpr double kCheckTolerance = 1e-9;
constexpr int64_t kCheckSamples = 2000;

// Steps of recorded angles the floor cases cycle over (k x 1024 doubles).
constexpr int64_t kFloorSamples = 1024;

// The box-counting data: joint 1 of the 3R arm, 10^6 samples after a
// transient of 10 circles (docs/MODEL.md section 3).
constexpr int64_t kBoxSamples = 1000000;
constexpr int kBoxArm = 3;
constexpr int64_t kBoxTransientCycles = 10;

[[noreturn]] void Fail(const std::string& message) {
  std::fprintf(stderr, "clpsweep_peers_bench: %s\n", message.c_str());
  std::exit(1);
}

// The arm and its initial posture.
struct Task {
  Arm arm;
  std::vector<double> q0;
};

Task MakeTask(int k) {
  Task task;
  task.arm = EqualArm(k);
  absl::StatusOr<std::vector<double>> q0 = ArcPosture(task.arm, kReference.At(0));
  if (!q0.ok()) Fail(absl::StrCat("no arc posture for ", k, "R: ", q0.status().ToString()));
  task.q0 = *std::move(q0);
  return task;
}

// How the engine's cases run their steps.
enum class EngineMode {
  kWindow,     // every step in the analysis window, statistics on, q not kept
  kTransient,  // every step but the last in the transient
  kRecorded,   // as kWindow, and q kept: what RunPoint asks for
};

SimulationRequest EngineRequest(const Task& task, int64_t steps, EngineMode mode) {
  SimulationRequest request;
  request.arm = task.arm;
  request.reference = kReference;
  request.dt = kDt;
  request.q0 = task.q0;
  const bool window = mode != EngineMode::kTransient;
  request.window_start = window ? 0 : steps - 1;
  request.window_samples = window ? steps : 1;
  request.record_q = mode == EngineMode::kRecorded;
  return request;
}

// Runs the engine and keeps q at samples [start, start + count]: count + 1
// columns, joint-major as in SimulationResult.
SimulationResult RecordEngine(const Task& task, int64_t start, int64_t count) {
  SimulationRequest request = EngineRequest(task, 1, EngineMode::kRecorded);
  request.window_start = start;
  request.window_samples = count;
  absl::StatusOr<SimulationResult> result = Simulate(request);
  if (!result.ok()) Fail(result.status().ToString());
  if (result->status != RunStatus::kOk) {
    Fail(absl::StrCat(task.arm.joints(), "R reference run stopped: ", RunStatusName(result->status),
                      " at sample ", result->stop_sample));
  }
  return *std::move(result);
}

// items are steps; ns_per_step is the CPU time of one step, as in
// engine_bench: an inverted rate, so the console prints it with its SI
// prefix ("61.5ns") and JSON holds it in seconds.
void SetStepCounters(benchmark::State& state, int64_t steps_per_iteration) {
  state.SetItemsProcessed(state.iterations() * steps_per_iteration);
  state.counters["ns_per_step"] = benchmark::Counter(
      static_cast<double>(steps_per_iteration),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

// ---------------------------------------------------------------------------
// The engine.

void BM_StepEngine(benchmark::State& state, int k, EngineMode mode) {
  const SimulationRequest request = EngineRequest(MakeTask(k), kStepsPerIteration, mode);
  {
    absl::StatusOr<SimulationResult> probe = Simulate(request);
    if (!probe.ok() || probe->status != RunStatus::kOk) {
      state.SkipWithError("the engine's run did not complete");
      return;
    }
  }
  for (auto _ : state) {
    absl::StatusOr<SimulationResult> result = Simulate(request);
    benchmark::DoNotOptimize(result);
  }
  SetStepCounters(state, kStepsPerIteration);
}

// ---------------------------------------------------------------------------
// Generic Eigen: what a user of the library writes without the 2 x 2
// closed form, with every size dynamic.

class EigenGenericStep {
 public:
  explicit EigenGenericStep(const Arm& arm)
      : l_(Eigen::Map<const Eigen::VectorXd>(arm.links.data(), arm.joints())),
        q_(arm.joints()),
        qd_(arm.joints()),
        px_(arm.joints()),
        py_(arm.joints()),
        v_(2),
        jacobian_(2, arm.joints()),
        cod_(2, arm.joints()) {}

  void Reset(absl::Span<const double> q) {
    for (int j = 0; j < q_.size(); ++j) q_[j] = q[j];
  }

  // From q_n to q_{n+1}.
  void Step(int64_t n) {
    const int k = static_cast<int>(q_.size());
    // Forward kinematics: joint positions p_j, then the tip.
    double th = 0, x = 0, y = 0;
    for (int j = 0; j < k; ++j) {
      px_[j] = x;
      py_[j] = y;
      th += q_[j];
      x += l_[j] * std::cos(th);
      y += l_[j] * std::sin(th);
    }
    // Column i of J is z x (tip - p_i).
    for (int i = 0; i < k; ++i) {
      jacobian_(0, i) = -(y - py_[i]);
      jacobian_(1, i) = x - px_[i];
    }
    const Eigen::Vector2d x_next = kReference.At(static_cast<double>(n + 1) * kDt);
    v_[0] = (x_next[0] - x) / kDt;
    v_[1] = (x_next[1] - y) / kDt;
    // The minimum-norm solution of J qd = v: J# v for a full-rank J.
    cod_.compute(jacobian_);
    qd_ = cod_.solve(v_);
    q_ += kDt * qd_;
  }

  const Eigen::VectorXd& q() const { return q_; }
  const Eigen::VectorXd& qd() const { return qd_; }
  bool ok() const { return true; }

 private:
  Eigen::VectorXd l_, q_, qd_, px_, py_, v_;
  Eigen::MatrixXd jacobian_;
  Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod_;
};

// ---------------------------------------------------------------------------
// Orocos KDL.

#ifdef CLPSWEEP_HAVE_KDL

// KDL solves for 6-D twists, and a chain of RotZ joints has a 6 x k Jacobian
// whose last row (angular velocity about z) is all ones. The unweighted
// ChainIkSolverVel_pinv would treat that row as a task, adding the
// constraint sum(qd) = rot.z and so removing one degree of redundancy: not
// the 2-D CLP. Weighted damped least squares with the task-space weight
// Ts = diag(1, 1, 0, 0, 0, 0) and identity joint weights gives the
// minimum-norm qd of the x-y task alone, which is J# v. Its damping acts only
// on singular values below eps, that is on the four rows Ts zeroes; a small
// lambda there keeps their 0/0 terms at 0 and changes nothing else.
constexpr double kKdlEps = 1e-5;
constexpr double kKdlLambda = 1e-3;
constexpr int kKdlMaxIter = 150;  // KDL's default

KDL::Chain MakeChain(const Arm& arm) {
  KDL::Chain chain;
  for (double l : arm.links) {
    chain.addSegment(
        KDL::Segment(KDL::Joint(KDL::Joint::RotZ), KDL::Frame(KDL::Vector(l, 0.0, 0.0))));
  }
  return chain;
}

// ChainIkSolverVel_wdls of KDL 1.5.1 fails an assertion on chains of fewer
// than 6 joints (it takes a 6 x 6 corner of its 6 x k matrix U; upstream
// orocos_kinematics_dynamics issue #403). This is the same computation,
// operation for operation, built from KDL's own parts (ChainJntToJacSolver
// and svd_eigen_HH) with that corner cut to 6 x min(6, k): the weighted
// Jacobian Ts J Mq, its SVD U S V^T, and qd = Mq V S^+ U^T Ts v, where S^+
// inverts the singular values at or above eps and damps the others. For
// k >= 6 the start-up check holds it to the class itself, and
// BM_Step/kdl_parts/16 times it beside BM_Step/kdl/16.
class KdlWdlsFromParts {
 public:
  KdlWdlsFromParts(const KDL::Chain& chain, double eps)
      : jnt2jac_(chain),
        nj_(static_cast<int>(chain.getNrOfJoints())),
        rank_(std::min(6, nj_)),
        eps_(eps),
        jac_(chain.getNrOfJoints()),
        weight_ts_(Eigen::MatrixXd::Identity(6, 6)),
        weight_js_(Eigen::MatrixXd::Identity(nj_, nj_)),
        jac_js_(6, nj_),
        jac_weighted_(6, nj_),
        u_(6, nj_),
        s_(nj_),
        v_(nj_, nj_),
        work_(nj_),
        ts_u_(6, rank_),
        js_v_(nj_, nj_),
        scaled_(nj_) {}

  void setWeightTS(const Eigen::MatrixXd& ts) { weight_ts_ = ts; }
  void setLambda(double lambda) { lambda_ = lambda; }

  int CartToJnt(const KDL::JntArray& q, const KDL::Twist& v, KDL::JntArray& qd) {
    if (jnt2jac_.JntToJac(q, jac_) < 0) return -1;
    jac_js_ = jac_.data.lazyProduct(weight_js_);
    jac_weighted_ = weight_ts_.lazyProduct(jac_js_);
    if (KDL::svd_eigen_HH(jac_weighted_, u_, s_, v_, work_, kKdlMaxIter) != 0) return -1;
    ts_u_ = weight_ts_.lazyProduct(u_.leftCols(rank_));
    js_v_ = weight_js_.lazyProduct(v_);
    // The damping ramps in as the sixth singular value falls below eps; with
    // fewer than 6 joints there is none, and it is fully on.
    const double sigma_min = nj_ >= 6 ? s_(5) : 0.0;
    const double ratio = sigma_min / eps_;
    const double lambda = sigma_min < eps_ ? std::sqrt(1.0 - ratio * ratio) * lambda_ : 0.0;
    for (int i = 0; i < nj_; ++i) {
      if (i >= rank_) {  // beyond the six task rows: a zero singular value
        scaled_(i) = 0.0;
        continue;
      }
      double projected = 0.0;  // (U^T Ts v)_i
      for (int j = 0; j < 6; ++j) projected += ts_u_(j, i) * v(j);
      const double sigma = s_(i);
      scaled_(i) = std::abs(sigma) < eps_ ? projected * (sigma / (sigma * sigma + lambda * lambda))
                                          : projected / sigma;
    }
    qd.data = js_v_.lazyProduct(scaled_);
    return 0;
  }

 private:
  KDL::ChainJntToJacSolver jnt2jac_;
  int nj_, rank_;
  double eps_, lambda_ = 0.0;
  KDL::Jacobian jac_;
  Eigen::MatrixXd weight_ts_, weight_js_, jac_js_, jac_weighted_, u_;
  Eigen::VectorXd s_;
  Eigen::MatrixXd v_;
  Eigen::VectorXd work_;
  Eigen::MatrixXd ts_u_, js_v_;
  Eigen::VectorXd scaled_;
};

// One CLP step with KDL: f(q) from ChainFkSolverPos_recursive, qd from the
// weighted solver `Ik` (ChainIkSolverVel_wdls or KdlWdlsFromParts).
template <typename Ik>
class KdlStep {
 public:
  explicit KdlStep(const Arm& arm)
      : chain_(MakeChain(arm)),
        fk_(chain_),
        ik_(chain_, kKdlEps),
        q_(chain_.getNrOfJoints()),
        qd_(chain_.getNrOfJoints()) {
    Eigen::MatrixXd ts = Eigen::MatrixXd::Zero(6, 6);
    ts(0, 0) = 1;
    ts(1, 1) = 1;
    ik_.setWeightTS(ts);
    ik_.setLambda(kKdlLambda);
  }
  KdlStep(const KdlStep&) = delete;  // the solvers hold a reference to chain_
  KdlStep& operator=(const KdlStep&) = delete;

  void Reset(absl::Span<const double> q) {
    for (unsigned j = 0; j < q_.rows(); ++j) q_(j) = q[j];
  }

  // From q_n to q_{n+1}.
  void Step(int64_t n) {
    ok_ &= fk_.JntToCart(q_, tip_) >= 0;
    const Eigen::Vector2d x_next = kReference.At(static_cast<double>(n + 1) * kDt);
    const KDL::Twist v(
        KDL::Vector((x_next[0] - tip_.p.x()) / kDt, (x_next[1] - tip_.p.y()) / kDt, 0.0),
        KDL::Vector::Zero());
    ok_ &= ik_.CartToJnt(q_, v, qd_) >= 0;
    q_.data += kDt * qd_.data;
  }

  const Eigen::VectorXd& q() const { return q_.data; }
  const Eigen::VectorXd& qd() const { return qd_.data; }
  bool ok() const { return ok_; }

 private:
  KDL::Chain chain_;
  KDL::ChainFkSolverPos_recursive fk_;
  Ik ik_;
  KDL::JntArray q_, qd_;
  KDL::Frame tip_;
  bool ok_ = true;
};

using KdlClassStep = KdlStep<KDL::ChainIkSolverVel_wdls>;
using KdlPartsStep = KdlStep<KdlWdlsFromParts>;

// The smallest chain ChainIkSolverVel_wdls of KDL 1.5.1 accepts.
constexpr int kKdlClassMinJoints = 6;

#endif  // CLPSWEEP_HAVE_KDL

// ---------------------------------------------------------------------------
// The peers: the timed loop and the start-up check.

template <typename Stepper>
void BM_StepPeer(benchmark::State& state, int k) {
  const Task task = MakeTask(k);
  Stepper stepper(task.arm);
  for (auto _ : state) {
    stepper.Reset(task.q0);
    for (int64_t n = 0; n < kStepsPerIteration; ++n) stepper.Step(n);
    benchmark::DoNotOptimize(stepper.q().data());
    benchmark::ClobberMemory();
  }
  if (!stepper.ok()) state.SkipWithError("a solver call failed");
  if (!stepper.q().allFinite()) state.SkipWithError("the trajectory diverged");
  SetStepCounters(state, kStepsPerIteration);
}

// The largest |qd_peer - qd_engine| (rad/s) over kCheckSamples consecutive
// states of the engine's trajectory, each peer step taken from the engine's
// q_n, with qd_engine = (q_{n+1} - q_n) / dt.
template <typename Stepper>
double MaxVelocityDifference(const Task& task, const SimulationResult& record) {
  const int k = task.arm.joints();
  Stepper stepper(task.arm);
  std::vector<double> q(k);
  double worst = 0;
  for (int64_t s = 0; s < kCheckSamples; ++s) {
    for (int j = 0; j < k; ++j) q[j] = record.joint(j)[s];
    stepper.Reset(q);
    stepper.Step(s);
    if (!stepper.ok()) return std::numeric_limits<double>::infinity();
    for (int j = 0; j < k; ++j) {
      const double engine_qd = (record.joint(j)[s + 1] - record.joint(j)[s]) / kDt;
      const double diff = std::abs(stepper.qd()[j] - engine_qd);
      if (std::isnan(diff)) return diff;
      worst = std::max(worst, diff);
    }
  }
  return worst;
}

template <typename Stepper>
void CheckPeer(const char* name, int k) {
  const Task task = MakeTask(k);
  const SimulationResult record = RecordEngine(task, 0, kCheckSamples);
  const double worst = MaxVelocityDifference<Stepper>(task, record);
  if (!(worst <= kCheckTolerance)) {
    Fail(absl::StrFormat(
        "%s disagrees with the engine for %dR: max |qd - qd_engine| = %g rad/s over %d "
        "steps (tolerance %g); its timings would not be of the same computation",
        name, k, worst, kCheckSamples, kCheckTolerance));
  }
  benchmark::AddCustomContext(absl::StrCat("check_", name, "_", k, "R"),
                              absl::StrFormat("max |qd - qd_engine| = %.3g rad/s", worst));
}

// ---------------------------------------------------------------------------
// The floor: the k + 1 sincos calls of a step and nothing else.

// Absolute angles th_j of kFloorSamples consecutive steps of the engine's
// trajectory (from the middle of a timed run), and the first step's index.
struct FloorAngles {
  int64_t n0 = 0;
  std::vector<double> th;  // th[s * k + j]
};

FloorAngles MakeFloorAngles(int k) {
  FloorAngles angles;
  angles.n0 = kStepsPerIteration / 2;
  const SimulationResult record = RecordEngine(MakeTask(k), angles.n0, kFloorSamples);
  angles.th.resize(static_cast<size_t>(kFloorSamples) * k);
  for (int64_t s = 0; s < kFloorSamples; ++s) {
    double th = 0;
    for (int j = 0; j < k; ++j) {
      th += record.joint(j)[s];
      angles.th[s * k + j] = th;
    }
  }
  return angles;
}

// Written the way the engine writes it (std::cos and std::sin of one angle,
// which the compiler fuses into sincos), with the results stored like J's.
// `chained`: the angles of step s + 1 depend on the last joint's result of
// step s through 0 * sin th_k (exact, and not foldable without
// -ffast-math), as the CLP recursion's next angles depend on this step's.
void BM_Floor(benchmark::State& state, int k, bool chained) {
  const FloorAngles angles = MakeFloorAngles(k);
  std::vector<double> out(2 * (k + 1));
  double* const o = out.data();
  benchmark::DoNotOptimize(o);
  for (auto _ : state) {
    double carry = 0;
    for (int64_t s = 0; s < kFloorSamples; ++s) {
      const double* th = angles.th.data() + s * k;
      for (int j = 0; j < k; ++j) {
        const double a = th[j] + carry;
        o[2 * j] = std::cos(a);
        o[2 * j + 1] = std::sin(a);
      }
      const double phase = kW0 * (static_cast<double>(angles.n0 + s + 1) * kDt);
      o[2 * k] = std::cos(phase);
      o[2 * k + 1] = std::sin(phase);
      benchmark::ClobberMemory();
      if (chained) carry = 0.0 * o[2 * k - 1];
    }
  }
  SetStepCounters(state, kFloorSamples);
}

// ---------------------------------------------------------------------------
// Box counting.

struct PhasePlane {
  std::vector<double> q, qd;  // kBoxSamples each: (q_1, qd_1), rad and rad/s
};

// Built on first use, so that runs filtered to the step cases skip it.
const PhasePlane& BoxData() {
  static const PhasePlane* const plane = [] {
    const Task task = MakeTask(kBoxArm);
    const int64_t transient =
        std::llround(kBoxTransientCycles * 2 * std::numbers::pi / (kW0 * kDt));
    const SimulationResult record = RecordEngine(task, transient, kBoxSamples);
    auto* p = new PhasePlane;
    const absl::Span<const double> q = record.joint(0);
    p->q.assign(q.begin(), q.begin() + kBoxSamples);
    p->qd.resize(kBoxSamples);
    for (int64_t n = 0; n < kBoxSamples; ++n) p->qd[n] = (q[n + 1] - q[n]) / kDt;
    return p;
  }();
  return *plane;
}

// Spreads the low 16 bits of v to the even bit positions.
uint32_t Spread(uint32_t v) {
  v &= 0x0000FFFFu;
  v = (v | (v << 8)) & 0x00FF00FFu;
  v = (v | (v << 4)) & 0x0F0F0F0Fu;
  v = (v | (v << 2)) & 0x33333333u;
  v = (v | (v << 1)) & 0x55555555u;
  return v;
}

// Plain point binning: each sample's cell at the finest level as a Morton
// key, sorted and deduplicated; a coarser level's cells are the keys shifted
// right by two bits per level, which keeps them sorted, so each level is
// one pass over the distinct keys. The cells and the fit follow
// docs/MODEL.md section 4 (and so equal the engine's point mode).
class PointSortCounter {
 public:
  BoxDimension Count(absl::Span<const double> x, absl::Span<const double> y,
                     const BoxCountOptions& options) {
    const int cells = 1 << options.j_max;
    const Axis ax(x, cells), ay(y, cells);
    keys_.resize(x.size());
    for (size_t n = 0; n < x.size(); ++n) {
      keys_[n] = Spread(ax.Cell(x[n])) | (Spread(ay.Cell(y[n])) << 1);
    }
    std::sort(keys_.begin(), keys_.end());
    keys_.erase(std::unique(keys_.begin(), keys_.end()), keys_.end());

    BoxDimension result;
    for (int level = options.j_min; level <= options.j_max; ++level) {
      const int shift = 2 * (options.j_max - level);
      int64_t count = 0;
      uint32_t last = 0;
      for (size_t n = 0; n < keys_.size(); ++n) {
        const uint32_t key = keys_[n] >> shift;
        if (n == 0 || key != last) ++count;
        last = key;
      }
      result.counts.push_back({level, std::ldexp(1.0, -level), count});
    }
    double su = 0, sv = 0, suu = 0, suv = 0;
    const double m = static_cast<double>(result.counts.size());
    for (const BoxCount& c : result.counts) {
      const double u = std::log(std::ldexp(1.0, c.j));
      const double v = std::log(static_cast<double>(c.count));
      su += u;
      sv += v;
      suu += u * u;
      suv += u * v;
    }
    result.dim = (suv - su * sv / m) / (suu - su * su / m);
    return result;
  }

 private:
  // [min, max] onto cells [0, n), the value max in the last cell.
  class Axis {
   public:
    Axis(absl::Span<const double> v, int n) : n_(n) {
      const auto [lo, hi] = std::minmax_element(v.begin(), v.end());
      min_ = *lo;
      range_ = *hi - *lo;
    }
    uint32_t Cell(double v) const {
      if (!(range_ >= 1e-12)) return 0;
      const int i = static_cast<int>(std::clamp((v - min_) / range_, 0.0, 1.0) * n_);
      return static_cast<uint32_t>(i < n_ ? i : n_ - 1);
    }

   private:
    int n_;
    double min_ = 0, range_ = 0;
  };

  std::vector<uint32_t> keys_;
};

void SetBoxCounters(benchmark::State& state, const BoxDimension& dim) {
  state.SetItemsProcessed(state.iterations() * kBoxSamples);
  state.counters["ns_per_sample"] = benchmark::Counter(
      static_cast<double>(kBoxSamples),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  state.counters["boxes_jmax"] = static_cast<double>(dim.counts.back().count);
  state.counters["dim"] = dim.dim;
}

void BM_BoxCountEngine(benchmark::State& state, BoxGeometry geometry) {
  const PhasePlane& data = BoxData();
  const BoxCountOptions options;
  BoxCounter counter;
  absl::StatusOr<BoxDimension> dim = counter.Count(data.q, data.qd, geometry, options);
  if (!dim.ok()) {
    state.SkipWithError(dim.status().ToString().c_str());
    return;
  }
  for (auto _ : state) {
    dim = counter.Count(data.q, data.qd, geometry, options);
    benchmark::DoNotOptimize(dim);
  }
  SetBoxCounters(state, *dim);
}

void BM_BoxCountPointSort(benchmark::State& state) {
  const PhasePlane& data = BoxData();
  const BoxCountOptions options;
  PointSortCounter counter;
  BoxDimension dim = counter.Count(data.q, data.qd, options);
  // Same cells as the engine's point mode, level by level, or the timing is
  // of something else.
  absl::StatusOr<BoxDimension> reference =
      BoxCountingDimension(data.q, data.qd, BoxGeometry::kPoints, options);
  if (!reference.ok() || reference->counts.size() != dim.counts.size()) {
    state.SkipWithError("the engine's point mode failed");
    return;
  }
  for (size_t i = 0; i < dim.counts.size(); ++i) {
    if (dim.counts[i].count != reference->counts[i].count) {
      state.SkipWithError("point_sort counts differ from the engine's point mode");
      return;
    }
  }
  for (auto _ : state) {
    dim = counter.Count(data.q, data.qd, options);
    benchmark::DoNotOptimize(dim);
  }
  SetBoxCounters(state, dim);
}

// ---------------------------------------------------------------------------
// Registration and the ratio summary.

// Registers one case. With --benchmark_repetitions it gets a "min" aggregate
// beside mean, median and stddev: on a shared machine interference only adds
// time, so the fastest repetition is the best estimate of a case's own cost.
template <typename Fn, typename... Args>
void Add(const std::string& name, benchmark::TimeUnit unit, Fn fn, Args... args) {
  benchmark::RegisterBenchmark(name.c_str(), fn, args...)
      ->Unit(unit)
      ->ComputeStatistics("min", [](const std::vector<double>& v) {
        return *std::min_element(v.begin(), v.end());
      });
}

void RegisterAll() {
  constexpr benchmark::TimeUnit kUs = benchmark::kMicrosecond;
  for (int k : kArms) {
    const std::string arm = absl::StrCat("/", k);
    Add("BM_Step/clpsweep" + arm, kUs, BM_StepEngine, k, EngineMode::kWindow);
    Add("BM_Step/clpsweep_transient" + arm, kUs, BM_StepEngine, k, EngineMode::kTransient);
    Add("BM_Step/clpsweep_recorded" + arm, kUs, BM_StepEngine, k, EngineMode::kRecorded);
#ifdef CLPSWEEP_HAVE_KDL
    if (k >= kKdlClassMinJoints) {
      Add("BM_Step/kdl" + arm, kUs, BM_StepPeer<KdlClassStep>, k);
      Add("BM_Step/kdl_parts" + arm, kUs, BM_StepPeer<KdlPartsStep>, k);
    } else {
      Add("BM_Step/kdl" + arm, kUs, BM_StepPeer<KdlPartsStep>, k);
    }
#endif
    Add("BM_Step/eigen_generic" + arm, kUs, BM_StepPeer<EigenGenericStep>, k);
    Add("BM_Floor/sincos" + arm, kUs, BM_Floor, k, false);
    Add("BM_Floor/sincos_chained" + arm, kUs, BM_Floor, k, true);
  }
  Add("BM_BoxCount/exact_traversal", benchmark::kMillisecond, BM_BoxCountEngine,
      BoxGeometry::kPolyline);
  Add("BM_BoxCount/point_bitmap", benchmark::kMillisecond, BM_BoxCountEngine, BoxGeometry::kPoints);
  Add("BM_BoxCount/point_sort", benchmark::kMillisecond, BM_BoxCountPointSort);
}

// Passes everything to the reporter that --benchmark_format chose and keeps
// each case's ns_per_step or ns_per_sample (with repetitions, their min),
// then prints the ratios on stderr, which leaves a JSON or CSV stdout
// intact.
class RatioReporter : public benchmark::BenchmarkReporter {
 public:
  explicit RatioReporter(benchmark::BenchmarkReporter* display) : display_(display) {}

  bool ReportContext(const Context& context) override { return display_->ReportContext(context); }

  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& run : runs) {
      if (run.error_occurred) continue;
      // A single run's value, replaced by its median, replaced by its min.
      int rank = 0;
      if (run.run_type == Run::RT_Aggregate) {
        if (run.aggregate_name == "median") {
          rank = 1;
        } else if (run.aggregate_name == "min") {
          rank = 2;
        } else {
          continue;
        }
      }
      for (const char* name : {"ns_per_step", "ns_per_sample"}) {
        const auto it = run.counters.find(name);
        if (it == run.counters.end()) continue;
        const std::string key = run.run_name.str();
        const auto seen = ranks_.find(key);
        if (seen != ranks_.end() && seen->second > rank) continue;
        values_[key] = it->second.value * 1e9;  // s -> ns
        ranks_[key] = rank;
      }
    }
    display_->ReportRuns(runs);
  }

  void Finalize() override {
    display_->Finalize();
    PrintSummary(std::cerr);
  }

 private:
  double Get(const std::string& key) const {
    const auto it = values_.find(key);
    return it == values_.end() ? std::nan("") : it->second;
  }

  void PrintSummary(std::ostream& out) const {
    if (values_.empty()) return;
    out << "\nns per step (CPU time) and ratios; for peer/clpsweep higher is better for "
           "clpsweep, for clpsweep/floor lower is\n";
    out << absl::StrFormat("%4s %9s %9s %9s %9s %9s %8s %8s | %8s %9s %10s %9s %10s\n", "k",
                           "clpsweep", "transient", "recorded", "kdl", "eigen", "sincos", "chained",
                           "kdl/clp", "eigen/clp", "clp/sincos", "tr/sincos", "tr/chained");
    for (int k : kArms) {
      const std::string s = absl::StrCat("/", k);
      const double clp = Get("BM_Step/clpsweep" + s), tr = Get("BM_Step/clpsweep_transient" + s);
      const double rec = Get("BM_Step/clpsweep_recorded" + s);
      const double kdl = Get("BM_Step/kdl" + s), eig = Get("BM_Step/eigen_generic" + s);
      const double floor = Get("BM_Floor/sincos" + s), chain = Get("BM_Floor/sincos_chained" + s);
      if (std::isnan(clp) && std::isnan(tr) && std::isnan(rec) && std::isnan(kdl) &&
          std::isnan(eig) && std::isnan(floor) && std::isnan(chain)) {
        continue;  // filtered out
      }
      out << absl::StrFormat(
          "%4d %9.1f %9.1f %9.1f %9.1f %9.1f %8.1f %8.1f | %8.1f %9.1f %10.2f %9.2f %10.2f\n", k,
          clp, tr, rec, kdl, eig, floor, chain, kdl / clp, eig / clp, clp / floor, tr / floor,
          tr / chain);
    }
    const double exact = Get("BM_BoxCount/exact_traversal");
    const double sorted = Get("BM_BoxCount/point_sort");
    const double bitmap = Get("BM_BoxCount/point_bitmap");
    if (!std::isnan(exact) || !std::isnan(sorted) || !std::isnan(bitmap)) {
      out << absl::StrFormat(
          "box counting, ns per sample: exact %.2f, point_sort %.2f, point_bitmap %.2f; "
          "exact/point_sort %.2f, exact/point_bitmap %.2f\n",
          exact, sorted, bitmap, exact / sorted, exact / bitmap);
    }

    // The project's goals, for the 3R arm.
    const double clp = Get("BM_Step/clpsweep/3");
    if (std::isnan(clp)) return;
    const auto verdict = [](double value, double goal, bool at_least) {
      if (std::isnan(value)) return std::string("not measured");
      const bool met = at_least ? value >= goal : value <= goal;
      return absl::StrFormat("%.2f, %s", value, met ? "met" : "NOT MET");
    };
    out << "goals (3R): KDL / clpsweep >= 30: " << verdict(Get("BM_Step/kdl/3") / clp, 30, true)
        << "; eigen_generic / clpsweep >= 5: "
        << verdict(Get("BM_Step/eigen_generic/3") / clp, 5, true)
        << "; clpsweep / sincos floor <= 1.5: "
        << verdict(clp / Get("BM_Floor/sincos/3"), 1.5, false) << "\n";
  }

  std::unique_ptr<benchmark::BenchmarkReporter> display_;
  std::map<std::string, double> values_;
  std::map<std::string, int> ranks_;
};

}  // namespace
}  // namespace clpsweep::engine

int main(int argc, char** argv) {
  using namespace clpsweep::engine;
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;

  benchmark::AddCustomContext(
      "task", "EqualArm(k), circle r = 1 m, rho = 0.1 m, w0 = 3 rad/s, dt = 1 ms, arc posture");
  benchmark::AddCustomContext("trig_per_step",
                              "floor: k + 1 sincos (k absolute joint angles, 1 reference "
                              "phase); the engine carries them, k + 1 sincos every 64 steps");
#ifdef CLPSWEEP_HAVE_KDL
  benchmark::AddCustomContext(
      "kdl", absl::StrCat(KDL_VERSION_STRING, "; ChainIkSolverVel_wdls for k >= ",
                          kKdlClassMinJoints, ", the same computation from KDL's parts below"));
  for (int k : kArms) {
    if (k >= kKdlClassMinJoints) {
      CheckPeer<KdlClassStep>("kdl", k);
      CheckPeer<KdlPartsStep>("kdl_parts", k);
    } else {
      CheckPeer<KdlPartsStep>("kdl", k);
    }
  }
#else
  benchmark::AddCustomContext("kdl", "not built (orocos_kdl not found at configure time)");
  std::fprintf(stderr,
               "clpsweep_peers_bench: built without Orocos KDL (orocos_kdl was not found at "
               "configure time); the BM_Step/kdl cases are left out\n");
#endif
  for (int k : kArms) CheckPeer<EigenGenericStep>("eigen_generic", k);

  RegisterAll();
  RatioReporter reporter(benchmark::CreateDefaultDisplayReporter());
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
