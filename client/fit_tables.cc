#include "client/fit_tables.h"

#include <cmath>
#include <functional>
#include <map>
#include <optional>
#include <set>
#include <tuple>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "client/csv.h"
#include "client/gnuplot.h"
#include "common/number.h"

namespace clpsweep::client {

using gnuplot::RobotName;
using gnuplot::Short;

namespace {

std::optional<double> Param(const v1::FitRow& row, const std::string& name) {
  auto it = row.params().find(name);
  if (it == row.params().end() || !std::isfinite(it->second)) return std::nullopt;
  return it->second;
}

double ParamOr(const v1::FitRow& row, const std::string& name, double fallback) {
  return Param(row, name).value_or(fallback);
}

// The rows of `kind`, in table order.
std::vector<const v1::FitRow*> SortedRows(const std::vector<v1::FitRow>& rows,
                                          const std::string& kind) {
  std::vector<const v1::FitRow*> out;
  for (const v1::FitRow& row : rows) {
    if (row.kind() == kind) out.push_back(&row);
  }
  const auto key = [](const v1::FitRow* row) {
    return std::make_tuple(row->robot(), ParamOr(*row, "robot_index", 0),
                           ParamOr(*row, "resolver_index", 0), ParamOr(*row, "w0", 0), row->r(),
                           row->joint(), row->rho());
  };
  std::stable_sort(out.begin(), out.end(),
                   [&](const v1::FitRow* a, const v1::FitRow* b) { return key(a) < key(b); });
  return out;
}

// Whether the rows hold more than one value of the column.
bool Varies(const std::vector<const v1::FitRow*>& rows,
            const std::function<double(const v1::FitRow&)>& column) {
  std::set<double> values;
  for (const v1::FitRow* row : rows) values.insert(column(*row));
  return values.size() > 1;
}

struct Column {
  std::string header;
  std::function<std::string(const v1::FitRow&)> cell;
};

std::vector<std::string> ParamNames(const std::string& kind) {
  if (kind == "fractional") return {"a", "b", "k", "alpha"};
  return {"a", "b", "c", "d"};
}

std::string RhoCell(const v1::FitRow& row, const std::function<std::string(double)>& number) {
  return row.kind() == "dc_law" && row.rho() == 0 ? "all" : number(row.rho());
}

std::string MarkdownCell(absl::string_view text) {
  std::string out;
  for (char c : text) {
    if (c == '|') out += '\\';
    out += (c == '\n' || c == '\r') ? ' ' : c;
  }
  return out;
}

}  // namespace

std::string FitTableMarkdown(const std::vector<v1::FitRow>& rows, const std::string& kind) {
  if (kind != "fractional" && kind != "dc_law") return "";
  const std::vector<const v1::FitRow*> sorted = SortedRows(rows, kind);
  const auto number = [](double v) { return Short(v); };
  const auto param = [](const std::string& name) {
    return [name](const v1::FitRow& row) {
      const std::optional<double> v = Param(row, name);
      return v ? Short(*v) : std::string("n/a");
    };
  };

  // Robots that share a joint count are told apart by their index.
  std::map<int, std::set<double>> robot_indices;
  for (const v1::FitRow* row : sorted) {
    robot_indices[row->robot()].insert(ParamOr(*row, "robot_index", 0));
  }
  std::vector<Column> columns;
  columns.push_back({"robot", [&](const v1::FitRow& row) {
                       std::string robot = RobotName(row.robot());
                       if (robot_indices[row.robot()].size() > 1) {
                         absl::StrAppend(&robot, " #", ParamOr(row, "robot_index", 0));
                       }
                       return robot;
                     }});
  columns.push_back({"joint", [](const v1::FitRow& row) { return absl::StrCat(row.joint()); }});
  if (kind == "fractional" && Varies(sorted, [](const v1::FitRow& row) { return row.r(); })) {
    columns.push_back({"r (m)", [&](const v1::FitRow& row) { return number(row.r()); }});
  }
  if (Varies(sorted, [](const v1::FitRow& row) { return ParamOr(row, "resolver_index", 0); })) {
    columns.push_back({"resolver", [](const v1::FitRow& row) {
                         return absl::StrCat("#", ParamOr(row, "resolver_index", 0));
                       }});
  }
  if (Varies(sorted, [](const v1::FitRow& row) { return ParamOr(row, "w0", 0); })) {
    columns.push_back({"w0 (rad/s)", param("w0")});
  }
  columns.push_back({"rho (m)", [&](const v1::FitRow& row) { return RhoCell(row, number); }});
  for (const std::string& name : ParamNames(kind)) columns.push_back({name, param(name)});
  if (kind == "fractional") {
    columns.push_back({"rms (dB)", param("rms_db")});
  } else {
    columns.push_back({"points", param("points")});
  }
  if (std::any_of(sorted.begin(), sorted.end(),
                  [](const v1::FitRow* row) { return !row->error().empty(); })) {
    columns.push_back({"error", [](const v1::FitRow& row) { return MarkdownCell(row.error()); }});
  }

  std::vector<std::string> header, separator;
  for (const Column& column : columns) {
    header.push_back(column.header);
    separator.push_back("---");
  }
  std::string out = absl::StrCat("| ", absl::StrJoin(header, " | "), " |\n|",
                                 absl::StrJoin(separator, "|"), "|\n");
  for (const v1::FitRow* row : sorted) {
    std::vector<std::string> cells;
    for (const Column& column : columns) cells.push_back(column.cell(*row));
    absl::StrAppend(&out, "| ", absl::StrJoin(cells, " | "), " |\n");
  }
  return out;
}

std::string FitTableCsv(const std::vector<v1::FitRow>& rows, const std::string& kind) {
  if (kind != "fractional" && kind != "dc_law") return "";
  const std::vector<const v1::FitRow*> sorted = SortedRows(rows, kind);
  const auto number = [](double v) { return std::isfinite(v) ? RoundTrip(v) : std::string(); };
  const auto param = [&](const std::string& name) {
    return [name, number](const v1::FitRow& row) {
      const std::optional<double> v = Param(row, name);
      return v ? number(*v) : std::string();
    };
  };
  std::vector<Column> columns;
  columns.push_back({"robot", [](const v1::FitRow& row) { return absl::StrCat(row.robot()); }});
  columns.push_back({"joint", [](const v1::FitRow& row) { return absl::StrCat(row.joint()); }});
  if (kind == "fractional") {
    columns.push_back({"r", [&](const v1::FitRow& row) { return number(row.r()); }});
  }
  columns.push_back({"rho", [&](const v1::FitRow& row) { return RhoCell(row, number); }});
  for (const std::string& name : ParamNames(kind)) columns.push_back({name, param(name)});
  if (kind == "fractional") {
    columns.push_back({"rms_db", param("rms_db")});
  } else {
    columns.push_back({"rms_ln", param("rms_ln")});
    columns.push_back({"points", param("points")});
  }
  for (const char* name : {"robot_index", "resolver_index", "w0"}) {
    columns.push_back({name, param(name)});
  }
  if (kind == "fractional") columns.push_back({"index", param("index")});
  columns.push_back({"error", [](const v1::FitRow& row) { return row.error(); }});

  std::vector<std::string> header;
  for (const Column& column : columns) header.push_back(column.header);
  std::string out = CsvRow(header);
  for (const v1::FitRow* row : sorted) {
    std::vector<std::string> cells;
    for (const Column& column : columns) cells.push_back(column.cell(*row));
    out += CsvRow(cells);
  }
  return out;
}

}  // namespace clpsweep::client
