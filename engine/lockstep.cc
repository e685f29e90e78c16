#include "engine/lockstep.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <new>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "engine/arm.h"
#include "engine/kinematics.h"
#include "engine/lockstep_internal.h"
#include "engine/point_internal.h"
#include "engine/settle.h"

namespace clpsweep::engine {

namespace li = lockstep_internal;

static_assert(li::kJoints == kMaxJoints);
static_assert(li::kAnchor == kTrigAnchor);
static_assert(li::kMaxTurn == kMaxSeriesTurn);
static_assert(li::kSingular == kSingularDet);

absl::string_view VectorIsaName(VectorIsa isa) {
  switch (isa) {
    case VectorIsa::kBaseline:
      return "baseline";
    case VectorIsa::kAvx2:
      return "avx2";
    case VectorIsa::kAvx512:
      return "avx512";
  }
  return "unknown";
}

absl::StatusOr<VectorIsa> ParseVectorIsa(absl::string_view name) {
  const std::string lower = absl::AsciiStrToLower(name);
  if (lower == "baseline") return VectorIsa::kBaseline;
  if (lower == "avx2") return VectorIsa::kAvx2;
  if (lower == "avx512") return VectorIsa::kAvx512;
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown instruction set '", name, "' (expected baseline, avx2 or avx512)"));
}

bool VectorIsaSupported(VectorIsa isa) {
  // __builtin_cpu_supports also checks that the operating system saves the
  // registers (XGETBV), not only that the CPU has the instructions.
  switch (isa) {
    case VectorIsa::kBaseline:
      return true;
    case VectorIsa::kAvx2:
      return __builtin_cpu_supports("avx2");
    case VectorIsa::kAvx512:
      return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq");
  }
  return false;
}

std::vector<VectorIsa> SupportedVectorIsas() {
  std::vector<VectorIsa> isas;
  for (VectorIsa isa : {VectorIsa::kBaseline, VectorIsa::kAvx2, VectorIsa::kAvx512}) {
    if (VectorIsaSupported(isa)) isas.push_back(isa);
  }
  return isas;
}

VectorIsa BestVectorIsa() {
  static const VectorIsa best = SupportedVectorIsas().back();
  return best;
}

namespace {

const li::KernelTable& Kernels(VectorIsa isa) {
  switch (isa) {
    case VectorIsa::kAvx2:
      return li::Avx2Kernels();
    case VectorIsa::kAvx512:
      return li::Avx512Kernels();
    case VectorIsa::kBaseline:
      break;
  }
  return li::BaselineKernels();
}

// Measured on the reference machine (docs/BENCHMARKS.md).
int DefaultGroups(VectorIsa isa) {
  switch (isa) {
    case VectorIsa::kBaseline:
      return 2;
    case VectorIsa::kAvx2:
      return 2;
    case VectorIsa::kAvx512:
      return 1;
  }
  return 1;
}

int KernelSlot(int joints) {
  for (int slot = 0; slot < li::kKernelSlots - 1; ++slot) {
    if (li::kFixedJoints[slot] == joints) return slot;
  }
  return li::kKernelSlots - 1;
}

VectorIsa IsaOf(const LockstepOptions& options) {
  return options.isa ? *options.isa : BestVectorIsa();
}

int GroupsOf(const LockstepOptions& options) {
  return options.groups > 0 ? options.groups : DefaultGroups(IsaOf(options));
}

}  // namespace

absl::Status ValidateLockstepOptions(const LockstepOptions& options) {
  if (options.groups < 0 || options.groups > li::kMaxGroups) {
    return absl::InvalidArgumentError(
        absl::StrCat("lockstep groups must be 0 (the default), 1 or 2, got ", options.groups));
  }
  if (!VectorIsaSupported(IsaOf(options))) {
    return absl::FailedPreconditionError(
        absl::StrCat("this CPU does not run the ", VectorIsaName(IsaOf(options)), " kernel"));
  }
  return absl::OkStatus();
}

int LockstepLanes(const LockstepOptions& options) {
  return Kernels(IsaOf(options)).width * GroupsOf(options);
}

struct LockstepTrajectories::State {
  li::LaneData data;
  li::KernelFn run[2][2] = {};  // [gp][trace]
  VectorIsa isa = VectorIsa::kBaseline;
  int lanes = 0;
  int joints = 0;
  uint32_t busy = 0;
  uint32_t parked = 0;  // free or stopped lanes holding a copy of a running lane's state
  RunStatus status[li::kMaxLanes] = {};

  uint32_t all() const { return lanes == 32 ? ~0u : (1u << lanes) - 1; }

  // A lane that runs nothing still goes through every step; it is given a
  // copy of a running lane's state, whose values stay ordinary, so that it
  // costs what a running lane does (never a subnormal's microcode assist)
  // and never anchors (only running lanes do).
  void Park() {
    li::LaneData& d = data;
    const uint32_t idle = all() & ~d.active & ~parked;
    if (idle == 0 || d.active == 0) return;
    const int from = __builtin_ctz(d.active);
    for (uint32_t lanes_left = idle; lanes_left != 0; lanes_left &= lanes_left - 1) {
      const int l = __builtin_ctz(lanes_left);
      for (int j = 0; j < joints; ++j) {
        d.links[j][l] = d.links[j][from];
        d.q[j][l] = d.q[j][from];
        d.ct[j][l] = d.ct[j][from];
        d.st[j][l] = d.st[j][from];
      }
      for (double* v : {d.r, d.rho, d.w0, d.dt, d.damping, d.gain, d.ref_cos_minus_1, d.ref_sin,
                        d.ref_c, d.ref_s, d.x_now0, d.x_now1}) {
        v[l] = v[from];
      }
      d.n[l] = d.n[from];
    }
    parked |= idle;
  }
};

LockstepTrajectories::LockstepTrajectories(std::unique_ptr<State> state)
    : state_(std::move(state)) {}
LockstepTrajectories::LockstepTrajectories(LockstepTrajectories&&) noexcept = default;
LockstepTrajectories& LockstepTrajectories::operator=(LockstepTrajectories&&) noexcept = default;
LockstepTrajectories::~LockstepTrajectories() = default;

absl::StatusOr<LockstepTrajectories> LockstepTrajectories::Create(int joints,
                                                                  const LockstepOptions& options) {
  if (joints < 2 || joints > kMaxJoints) {
    return absl::InvalidArgumentError(
        absl::StrCat("a lockstep batch needs 2..", kMaxJoints, " joints, got ", joints));
  }
  if (absl::Status s = ValidateLockstepOptions(options); !s.ok()) return s;
  auto state = std::make_unique<State>();
  state->isa = IsaOf(options);
  const li::KernelTable& table = Kernels(state->isa);
  const int groups = GroupsOf(options);
  const int slot = KernelSlot(joints);
  for (int gp = 0; gp < 2; ++gp) {
    for (int trace = 0; trace < 2; ++trace) {
      state->run[gp][trace] = table.run[slot][groups - 1][gp][trace];
    }
  }
  state->lanes = table.width * groups;
  state->joints = joints;
  state->data.joints = joints;
  return LockstepTrajectories(std::move(state));
}

int LockstepTrajectories::lanes() const { return state_->lanes; }
int LockstepTrajectories::joints() const { return state_->joints; }
VectorIsa LockstepTrajectories::isa() const { return state_->isa; }
bool LockstepTrajectories::busy(int lane) const { return (state_->busy >> lane) & 1; }
RunStatus LockstepTrajectories::status(int lane) const { return state_->status[lane]; }
int64_t LockstepTrajectories::sample(int lane) const { return state_->data.n[lane]; }
double LockstepTrajectories::time(int lane) const {
  return static_cast<double>(state_->data.n[lane]) * state_->data.dt[lane];
}
double LockstepTrajectories::q(int lane, int joint) const { return state_->data.q[joint][lane]; }

absl::Status LockstepTrajectories::Start(int lane, const TrajectoryRequest& request) {
  if (absl::Status s = ValidateTrajectoryRequest(request); !s.ok()) return s;
  if (!request.excitation.empty()) {
    return absl::InvalidArgumentError("a lockstep lane runs no excitation");
  }
  if (request.arm.joints() != state_->joints) {
    return absl::InvalidArgumentError(absl::StrCat("a lane of a ", state_->joints,
                                                   "-joint batch cannot run an arm of ",
                                                   request.arm.joints(), " joints"));
  }
  if (busy(lane)) return absl::FailedPreconditionError(absl::StrCat("lane ", lane, " is busy"));
  // What KernelRun's constructor (simulate.cc) computes, for this lane.
  li::LaneData& d = state_->data;
  const int k = state_->joints;
  for (int j = 0; j < k; ++j) {
    d.links[j][lane] = request.arm.links[j];
    d.q[j][lane] = request.q0[j];
    d.ct[j][lane] = 0;
    d.st[j][lane] = 0;
  }
  const CircleReference& circle = request.reference;
  const ResolverOptions& resolver = request.resolver;
  d.r[lane] = circle.r;
  d.rho[lane] = circle.rho;
  d.w0[lane] = circle.w0;
  d.dt[lane] = request.dt;
  d.damping[lane] =
      resolver.kind == ResolverKind::kDls ? resolver.dls_lambda * resolver.dls_lambda : 0.0;
  d.gain[lane] = resolver.gp_gain;
  const double ref_turn = circle.w0 * request.dt;
  if (std::abs(ref_turn) <= kMaxSeriesTurn) {
    TurnSeries(ref_turn, &d.ref_cos_minus_1[lane], &d.ref_sin[lane]);
  } else {
    d.ref_cos_minus_1[lane] = std::cos(ref_turn) - 1;
    d.ref_sin[lane] = std::sin(ref_turn);
  }
  const double phase = circle.w0 * (static_cast<double>(int64_t{0}) * request.dt);
  d.ref_c[lane] = std::cos(phase);
  d.ref_s[lane] = std::sin(phase);
  d.x_now0[lane] = circle.r + circle.rho * d.ref_c[lane];
  d.x_now1[lane] = circle.rho * d.ref_s[lane];
  d.n[lane] = 0;
  const uint32_t bit = 1u << lane;
  d.active |= bit;
  d.carried &= ~bit;
  d.olp = resolver.kind == ResolverKind::kOlp ? d.olp | bit : d.olp & ~bit;
  d.gp = resolver.kind == ResolverKind::kGp ? d.gp | bit : d.gp & ~bit;
  state_->busy |= bit;
  state_->parked &= ~bit;
  state_->status[lane] = RunStatus::kOk;
  return absl::OkStatus();
}

void LockstepTrajectories::Release(int lane) {
  const uint32_t bit = 1u << lane;
  state_->busy &= ~bit;
  state_->data.active &= ~bit;
}

RunStatus LockstepTrajectories::Observe(int lane, const TrajectorySink& sink) {
  State& state = *state_;
  if (state.status[lane] != RunStatus::kOk) return state.status[lane];
  // EvaluateArmAt of simulate.cc, for this lane.
  li::LaneData& d = state.data;
  const int k = state.joints;
  JointVector<Eigen::Dynamic> l(k), q(k), ct(k), st(k);
  for (int j = 0; j < k; ++j) {
    l[j] = d.links[j][lane];
    q[j] = d.q[j][lane];
    ct[j] = d.ct[j][lane];
    st[j] = d.st[j][lane];
  }
  const uint32_t bit = 1u << lane;
  const int64_t n = d.n[lane];
  if ((d.carried & bit) == 0 || n % kTrigAnchor == 0) {
    AbsoluteAngleTrig<Eigen::Dynamic>(q, &ct, &st);
    for (int j = 0; j < k; ++j) {
      d.ct[j][lane] = ct[j];
      d.st[j][lane] = st[j];
    }
    d.carried |= bit;
  }
  ArmState<Eigen::Dynamic> arm;
  EvaluateArmFromTrig<Eigen::Dynamic>(l, ct, st, &arm);
  const double det = arm.det();
  if (!(std::isfinite(det) && det > kSingularDet)) {
    state.status[lane] = std::isfinite(det) ? RunStatus::kSingular : RunStatus::kDiverged;
    d.active &= ~bit;
    state.parked &= ~bit;
    return state.status[lane];
  }
  if (sink.record != nullptr) {
    for (int j = 0; j < k; ++j) sink.record[j * sink.stride + (n - sink.origin)] = q[j];
  }
  return RunStatus::kOk;
}

int64_t LockstepTrajectories::Advance(int64_t steps, absl::Span<const TrajectorySink> sinks) {
  State& state = *state_;
  li::LaneData& d = state.data;
  if (steps <= 0 || d.active == 0) return 0;
  state.Park();
  const uint32_t running = d.active;
  bool trace = false;
  for (int l = 0; l < state.lanes; ++l) {
    const TrajectorySink& sink = sinks[l];
    const bool runs = (running >> l) & 1;
    if (runs && sink.record != nullptr) {
      d.column[l] = sink.record + (d.n[l] - sink.origin);
      d.stride[l] = sink.stride;
      d.column_step[l] = 1;
      trace = true;
    } else {
      d.column[l] = d.scratch;
      d.stride[l] = 1;
      d.column_step[l] = 0;
    }
    const WindowSums sums = runs && sink.sums != nullptr ? *sink.sums : WindowSums{};
    trace |= runs && sink.sums != nullptr;
    d.error2_max[l] = sums.error2_max;
    d.det_min[l] = sums.det_min;
    d.det_max[l] = sums.det_max;
    d.mu_sum[l] = sums.mu_sum;
    d.lambda_min_sum[l] = sums.lambda_min_sum;
    d.lambda_max_sum[l] = sums.lambda_max_sum;
  }
  d.stopped = 0;
  d.diverged = 0;
  const bool gp = (d.gp & running) != 0;
  const int64_t done = state.run[gp][trace](d, steps);
  for (int l = 0; l < state.lanes; ++l) {
    if (((running >> l) & 1) == 0 || sinks[l].sums == nullptr) continue;
    WindowSums& sums = *sinks[l].sums;
    sums.count += done;
    sums.error2_max = d.error2_max[l];
    sums.det_min = d.det_min[l];
    sums.det_max = d.det_max[l];
    sums.mu_sum = d.mu_sum[l];
    sums.lambda_min_sum = d.lambda_min_sum[l];
    sums.lambda_max_sum = d.lambda_max_sum[l];
  }
  for (uint32_t lanes = d.stopped; lanes != 0; lanes &= lanes - 1) {
    const int l = __builtin_ctz(lanes);
    state.status[l] = (d.diverged >> l) & 1 ? RunStatus::kDiverged : RunStatus::kSingular;
  }
  state.parked &= ~d.stopped;
  return done;
}

int LockstepGroup(const PointSpec& spec) {
  return 2 * spec.arm.joints() + (spec.resolver.kind == ResolverKind::kGp ? 1 : 0);
}

namespace {

// One point in a lane: its metrics run as RunPoint's (point.cc), driven
// segment by segment: the transient's probes (TransientProbes), then the
// window's blocks (RecordWindow), each segment a number of samples to
// advance with a sink.
struct LaneJob {
  enum class Phase {
    kSkip,    // to the transient's next probe
    kProbe,   // through the probe's samples
    kTail,    // to the window's first sample
    kWindow,  // through a block of the window
  };

  int64_t token = 0;
  const PointSpec* spec = nullptr;
  std::vector<double> q0;
  std::optional<TransientProbes> probes;
  std::vector<double> probe;  // 4 k
  point_internal::MetricsRun run;
  Phase phase = Phase::kSkip;
  int block = 0;
  int64_t end = 0;  // the segment's last sample + 1
  TrajectorySink sink;
};

class Runner {
 public:
  Runner(PointQueue& queue, const LockstepOptions& options)
      : queue_(queue), options_(options), lanes_(LockstepLanes(options)), jobs_(lanes_),
        sinks_(lanes_) {}

  void Run() {
    // Every point taken gets its result: one that the memory left short
    // of, FAILED.
    while (true) {
      try {
        RunUntilEmpty();
        return;
      } catch (const std::bad_alloc&) {
        Abandon("out of memory");
      }
    }
  }

 private:
  void RunUntilEmpty() {
    while (true) {
      if (queue_.Stopping()) {
        Abandon("stopped before it finished");
        return;
      }
      if (busy_ == 0 && !StartGroup()) return;
      Fill();
      if (busy_ == 0) continue;
      // Every busy lane now has samples to go.
      int64_t steps = std::numeric_limits<int64_t>::max();
      for (int l = 0; l < lanes_; ++l) {
        if ((busy_ >> l) & 1) steps = std::min(steps, jobs_[l].end - batch_->sample(l));
        sinks_[l] = (busy_ >> l) & 1 ? jobs_[l].sink : TrajectorySink{};
      }
      batch_->Advance(steps, sinks_);
      for (int l = 0; l < lanes_; ++l) {
        if ((busy_ >> l) & 1) Next(l);
      }
    }
  }

  // A batch for the group of the next point of any group; false when the
  // queue has none.
  bool StartGroup() {
    const PointSpec* spec;
    int64_t token;
    while (queue_.Take(-1, &spec, &token)) {
      group_ = LockstepGroup(*spec);
      if (!batch_ || batch_->joints() != spec->arm.joints()) {
        absl::StatusOr<LockstepTrajectories> batch =
            LockstepTrajectories::Create(spec->arm.joints(), options_);
        if (!batch.ok()) {
          queue_.Done(token, point_internal::FailedPoint(batch.status().message()));
          continue;
        }
        batch_ = *std::move(batch);
      }
      if (Begin(0, spec, token)) return true;
    }
    return false;
  }

  // Takes points of the batch's group into its free lanes.
  void Fill() {
    for (int l = 0; l < lanes_; ++l) {
      const PointSpec* spec;
      int64_t token;
      while (((busy_ >> l) & 1) == 0 && queue_.Take(group_, &spec, &token)) Begin(l, spec, token);
    }
  }

  // Starts a point in free lane `l`; false (with its result given) when it
  // does not run.
  bool Begin(int l, const PointSpec* spec, int64_t token) {
    try {
      return TryBegin(l, spec, token);
    } catch (const std::bad_alloc&) {
      if ((busy_ >> l) & 1) {
        End(l, point_internal::FailedPoint("out of memory"));
      } else {
        queue_.Done(token, point_internal::FailedPoint("out of memory"));
      }
      return false;
    }
  }

  bool TryBegin(int l, const PointSpec* spec, int64_t token) {
    absl::StatusOr<std::vector<double>> q0 = point_internal::InitialPosture(*spec);
    if (!q0.ok()) {
      queue_.Done(token, point_internal::FailedPoint(q0.status().message()));
      return false;
    }
    if (absl::Status s = batch_->Start(l, point_internal::MetricsRequest(*spec, *q0)); !s.ok()) {
      queue_.Done(token, point_internal::FailedPoint(s.message()));
      return false;
    }
    LaneJob& job = jobs_[l];
    job = LaneJob{};
    job.token = token;
    job.spec = spec;
    job.q0 = *std::move(q0);
    job.probes.emplace(job.q0, spec->w0, spec->dt, spec->transient, /*keep_steps=*/true);
    job.probe.resize(4 * static_cast<size_t>(spec->arm.joints()));
    busy_ |= 1u << l;
    PlanTransient(job);
    Next(l);
    return true;
  }

  void Next(int l) {
    try {
      TryNext(l);
    } catch (const std::bad_alloc&) {
      End(l, point_internal::FailedPoint("out of memory"));
    }
  }

  static void PlanTransient(LaneJob& job) {
    job.sink = TrajectorySink{};
    if (!job.probes->done()) {
      job.phase = LaneJob::Phase::kSkip;
      job.end = job.probes->first_sample();
    } else {
      job.phase = LaneJob::Phase::kTail;
      job.end = job.probes->window_sample();
    }
  }

  // Moves lane `l` on to its next segment with samples to go, or finishes
  // its point: what RunTransient, RecordWindow and SimulateMetrics do
  // between their calls to Advance.
  void TryNext(int l) {
    LaneJob& job = jobs_[l];
    while (true) {
      if (batch_->status(l) != RunStatus::kOk) {
        const bool window = job.phase == LaneJob::Phase::kWindow;
        job.run.Stop(batch_->status(l), batch_->time(l), window ? "simulation" : "transient");
        Finish(l);
        return;
      }
      if (job.end > batch_->sample(l)) return;
      switch (job.phase) {
        case LaneJob::Phase::kSkip:
          job.phase = LaneJob::Phase::kProbe;
          job.end = job.probes->first_sample() + 3;
          job.sink = {.record = job.probe.data(), .stride = 4, .origin = job.probes->first_sample()};
          break;
        case LaneJob::Phase::kProbe:
          if (batch_->Observe(l, job.sink) != RunStatus::kOk) continue;  // stopped
          job.probes->Take(job.probe);
          PlanTransient(job);
          break;
        case LaneJob::Phase::kTail:
          job.run.transient = job.probes->Finish();
          job.run.StartWindow(*job.spec, batch_->sample(l));
          job.run.AllocateWindow(job.spec->arm.joints());
          job.phase = LaneJob::Phase::kWindow;
          job.block = 0;
          job.end = job.run.BlockEnd(0);
          job.sink = {.record = job.run.window.q.data(),
                      .stride = job.run.window.stride,
                      .origin = job.run.window_start,
                      .sums = &job.run.blocks[0]};
          break;
        case LaneJob::Phase::kWindow:
          if (++job.block < static_cast<int>(job.run.blocks.size())) {
            job.end = job.run.BlockEnd(job.block);
            job.sink.sums = &job.run.blocks[job.block];
            break;
          }
          job.sink.sums = nullptr;
          if (batch_->Observe(l, job.sink) != RunStatus::kOk) continue;  // stopped
          job.run.EndWindow();
          Finish(l);
          return;
      }
    }
  }

  // The lane's point has run: it is analysed now, on this thread, and the
  // lane takes the next point before the batch steps again. (The other
  // lanes wait for the analysis, which costs this core what it would cost
  // it later; the window's record is freed as soon as it is analysed.)
  void Finish(int l) {
    LaneJob job = std::move(jobs_[l]);
    jobs_[l] = LaneJob{};
    batch_->Release(l);
    busy_ &= ~(1u << l);
    PointResult result;
    try {
      result = point_internal::FinishPoint(*job.spec, std::move(job.q0), job.run);
    } catch (const std::bad_alloc&) {
      result = point_internal::FailedPoint("out of memory");
    }
    queue_.Done(job.token, std::move(result));
  }

  void End(int l, PointResult result) {
    const int64_t token = jobs_[l].token;
    jobs_[l] = LaneJob{};
    batch_->Release(l);
    busy_ &= ~(1u << l);
    queue_.Done(token, std::move(result));
  }

  void Abandon(absl::string_view why) {
    for (int l = 0; l < lanes_; ++l) {
      if ((busy_ >> l) & 1) End(l, point_internal::FailedPoint(why));
    }
  }

  PointQueue& queue_;
  const LockstepOptions options_;
  const int lanes_;
  std::optional<LockstepTrajectories> batch_;
  int group_ = -1;
  uint32_t busy_ = 0;
  std::vector<LaneJob> jobs_;
  std::vector<TrajectorySink> sinks_;
};

}  // namespace

void RunPointsInLockstep(PointQueue& queue, const LockstepOptions& options) {
  std::optional<Runner> runner;
  try {
    runner.emplace(queue, options);
  } catch (const std::bad_alloc&) {
    return;  // no point taken
  }
  runner->Run();
}

}  // namespace clpsweep::engine
