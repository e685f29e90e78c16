#include "client/result_json.h"

#include <string>
#include <vector>

#include "engine/version.h"

namespace clpsweep::client {

using nlohmann::json;

namespace {

template <typename T>
json Optional(const std::optional<T>& value) {
  return value ? json(*value) : json(nullptr);
}

}  // namespace

json BoxDimensionToJson(const engine::BoxDimension& dim) {
  json counts = json::array();
  for (const engine::BoxCount& c : dim.counts) {
    counts.push_back({{"j", c.j}, {"eps", c.eps}, {"count", c.count}});
  }
  return {
      {"dim_c", dim.dim}, {"r2", dim.r2}, {"stderr", Optional(dim.stderr_dim)}, {"counts", counts}};
}

namespace {

json FitToJson(const engine::JointResponse& response) {
  if (!response.fit) return {{"error", response.fit_error}};
  const engine::FractionalModel& m = response.fit->model;
  return {{"k", m.k}, {"a", m.a}, {"b", m.b}, {"alpha", m.alpha}, {"rms_db", response.fit->rms_db}};
}

}  // namespace

json LyapunovToJson(const engine::PointSpec& spec, const engine::LyapunovResult& lyapunov,
                    bool full) {
  const engine::LyapunovSpectrum& s = lyapunov.spectrum;
  std::vector<double> std_per_second;
  for (double v : s.block_std) std_per_second.push_back(lyapunov.PerSecond(v));
  json out = {{"per_step", s.exponents},
              {"per_second", lyapunov.ExponentsPerSecond()},
              {"per_cycle", lyapunov.ExponentsPerCycle()},
              {"block_std_per_second", std_per_second},
              {"kaplan_yorke", s.kaplan_yorke},
              {"reorthonormalize_every", spec.analyses.lyapunov_options.reorthonormalize_every},
              {"blocks", spec.analyses.lyapunov_options.blocks}};
  if (full) {
    // Row t: the running estimates, per second, after steps[t] steps.
    const size_t k = s.exponents.size();
    json rows = json::array();
    for (size_t t = 0; k > 0 && t < s.convergence_steps.size(); ++t) {
      std::vector<double> row;
      for (size_t j = 0; j < k; ++j) row.push_back(lyapunov.PerSecond(s.convergence[t * k + j]));
      rows.push_back(row);
    }
    out["convergence"] = {{"steps", s.convergence_steps}, {"per_second", rows}};
  }
  return out;
}

json PointResultToJson(const engine::PointSpec& spec, const engine::PointResult& result,
                       bool full) {
  json out;
  out["engine_version"] = std::string(engine::EngineVersion());
  out["status"] = std::string(engine::PointStatusName(result.status));
  if (!result.error.empty()) out["error"] = result.error;
  if (result.status == engine::PointStatus::kSingular ||
      result.status == engine::PointStatus::kDiverged) {
    out["stop_time"] = result.stop_time;
  }
  out["robot"] = spec.arm.joints();
  out["resolver"] = std::string(engine::ResolverName(spec.resolver.kind));
  out["r"] = spec.r;
  out["rho"] = spec.rho;
  out["w0"] = spec.w0;
  out["dt"] = spec.dt;
  out["cycles"] = spec.cycles;
  out["transient"] = std::string(engine::TransientModeName(spec.transient.mode));
  out["q0"] = result.q0;
  if (result.status != engine::PointStatus::kOk) return out;

  out["transient_cycles"] = result.transient_cycles;
  out["settled"] = result.settled;
  out["regime"] = std::string(engine::RegimeName(result.regime));
  out["settle_step"] = Optional(result.settle_step);
  if (result.dim_l_blocks) {
    out["dim_l_blocks"] = {{"values", result.dim_l_blocks->values},
                           {"min", result.dim_l_blocks->min},
                           {"max", result.dim_l_blocks->max},
                           {"std", result.dim_l_blocks->std}};
  } else {
    out["dim_l_blocks"] = nullptr;
  }

  out["tracking_error_max"] = result.tracking_error_max;
  out["mu_min"] = result.mu_min;
  out["mu_mean"] = result.mu_mean;
  out["mu_max"] = result.mu_max;
  out["lambda1"] = result.lambda1;
  out["lambda2"] = result.lambda2;
  out["dim_l"] = Optional(result.dim_l);
  if (!result.dim_l) out["dim_l_reason"] = result.dim_l_reason;
  out["drift_norm"] = result.drift_norm;
  out["drift_cycles"] = result.drift_cycles;
  json dim_c = json::array(), r2 = json::array(), drift = json::array(), dc = json::array();
  json stderr_dim = json::array();
  json box_counts = json::array(), fits = json::array();
  for (const engine::JointMetrics& joint : result.joints) {
    dim_c.push_back(joint.dim_c ? json(joint.dim_c->dim) : json(nullptr));
    r2.push_back(joint.dim_c ? json(joint.dim_c->r2) : json(nullptr));
    stderr_dim.push_back(joint.dim_c ? Optional(joint.dim_c->stderr_dim) : json(nullptr));
    box_counts.push_back(joint.dim_c ? BoxDimensionToJson(*joint.dim_c)["counts"] : json(nullptr));
    drift.push_back(joint.drift);
    dc.push_back(joint.dc);
    if (joint.response) fits.push_back(FitToJson(*joint.response));
  }
  out["dim_c"] = dim_c;
  out["dim_c_r2"] = r2;
  out["dim_c_stderr"] = stderr_dim;
  out["box_counts"] = box_counts;
  out["drift"] = drift;
  out["dc"] = dc;
  if (result.lyapunov) out["lyapunov"] = LyapunovToJson(spec, *result.lyapunov, full);
  if (!fits.empty()) {
    out["response"] = {
        {"excitation", std::string(engine::ExcitationKindName(spec.experiment.excitation.kind))},
        {"channel", std::string(engine::ChannelName(spec.experiment.excitation.channel))},
        {"fits", fits}};
  }
  if (full) {
    out["settle_steps"] = result.settle_steps;
    json joints = json::array();
    for (const engine::JointMetrics& joint : result.joints) {
      json j;
      if (joint.spectrum) {
        j["spectrum"] = {{"ratio", joint.spectrum->ratio},
                         {"magnitude", joint.spectrum->magnitude}};
      }
      if (joint.phase_plane) {
        j["phase_plane"] = {{"q", joint.phase_plane->q}, {"qd", joint.phase_plane->qd}};
      }
      if (joint.response) {
        json w = json::array(), magnitude = json::array(), phase = json::array();
        for (const engine::ResponseBand& band : joint.response->bands) {
          w.push_back(band.w);
          magnitude.push_back(std::abs(band.g));
          phase.push_back(std::arg(band.g));
        }
        j["response"] = {{"w", w}, {"magnitude", magnitude}, {"phase", phase}};
      }
      joints.push_back(j);
    }
    out["joints"] = joints;
  }
  return out;
}

}  // namespace clpsweep::client
