#include "client/point_text.h"

#include <algorithm>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace clpsweep::client {
namespace {

std::string Num(const nlohmann::json& v) {
  return v.is_number() ? absl::StrFormat("%.4g", v.get<double>()) : std::string("-");
}

std::string Str(const nlohmann::json& j, const char* key) {
  return j.contains(key) && j[key].is_string() ? j[key].get<std::string>() : std::string("-");
}

const nlohmann::json& At(const nlohmann::json& j, const char* key) {
  static const nlohmann::json kNull;
  return j.contains(key) ? j[key] : kNull;
}

const nlohmann::json& Item(const nlohmann::json& array, size_t i) {
  static const nlohmann::json kNull;
  return array.is_array() && i < array.size() ? array[i] : kNull;
}

}  // namespace

std::string PointText(const nlohmann::json& p) {
  std::string out = absl::StrCat("point ", At(p, "index").is_number() ? At(p, "index").dump() : "?",
                                 ": ", Num(At(p, "robot")), "R ",
                                 absl::AsciiStrToUpper(Str(p, "resolver")),
                                 ", r = ", Num(At(p, "r")), " m, rho = ", Num(At(p, "rho")),
                                 " m, w0 = ", Num(At(p, "w0")), " rad/s, ",
                                 Num(At(p, "cycles")), " cycles\n");
  absl::StrAppend(&out, "status ", Str(p, "status"));
  if (p.contains("error")) absl::StrAppend(&out, ": ", Str(p, "error"));
  if (p.contains("regime")) {
    absl::StrAppend(&out, ", regime ", Str(p, "regime"), " after ",
                    Num(At(p, "transient_cycles")), " transient cycles (",
                    At(p, "settled").is_boolean() && At(p, "settled").get<bool>() ? "settled"
                                                                                  : "not settled",
                    ")");
  }
  out += "\n";
  if (Str(p, "status") != "OK") return out;
  const nlohmann::json& blocks = At(p, "dim_l_blocks");
  absl::StrAppend(&out, "dim_L ", Num(At(p, "dim_l")),
                  blocks.is_object()
                      ? absl::StrCat(" (blocks ", Num(At(blocks, "min")), " .. ",
                                     Num(At(blocks, "max")), ")")
                      : p.contains("dim_l_reason") ? absl::StrCat(" (", Str(p, "dim_l_reason"), ")")
                                                   : "",
                  ", lambda1 ", Num(At(p, "lambda1")), ", lambda2 ", Num(At(p, "lambda2")), "\n");
  absl::StrAppend(&out, "tracking error max ", Num(At(p, "tracking_error_max")),
                  " m, manipulability ", Num(At(p, "mu_min")), " .. ", Num(At(p, "mu_max")),
                  " (mean ", Num(At(p, "mu_mean")), ")\n");
  absl::StrAppend(&out, absl::StrFormat("%5s %9s %9s %9s %9s\n", "joint", "dim_C", "+-stderr",
                                        "drift", "DC"));
  const nlohmann::json& dim_c = At(p, "dim_c");
  const size_t joints = dim_c.is_array() ? dim_c.size() : 0;
  for (size_t i = 0; i < joints; ++i) {
    absl::StrAppend(&out, absl::StrFormat("%5d %9s %9s %9s %9s\n", i + 1, Num(Item(dim_c, i)),
                                          Num(Item(At(p, "dim_c_stderr"), i)),
                                          Num(Item(At(p, "drift"), i)), Num(Item(At(p, "dc"), i))));
  }
  return out;
}

}  // namespace clpsweep::client
