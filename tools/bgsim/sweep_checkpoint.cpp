// bgsim sweep --resume: the checkpoint file (sweep_checkpoint.hpp).
//
// Format: a JSON object a line. The first:
//   {"format":"bondgraph-sweep-checkpoint","version":1,"identity":HEX,"cases":N,"columns":M}
// then one per finished case, in the order they finished:
//   {"case":I,"ok":true,"values":[...]}  or  {"case":I,"ok":false,"error":TEXT}
// Values are JSON numbers, which read back as the same double (nlohmann writes the shortest
// text that does), or the strings "nan", "inf", "-inf". A case's point is not written: it is
// the plan's, from the case index.

#include "sweep_checkpoint.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>

#include <nlohmann/json.hpp>

#include "bondgraph/diagnostic.hpp"

namespace bgsim {

namespace {

using Json = nlohmann::json;
using bondgraph::Error;

constexpr const char* kFormat = "bondgraph-sweep-checkpoint";

Json value_json(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  return x;
}

}  // namespace

std::string sweep_identity(const std::string& sweep_text, const std::string& model_text) {
  std::uint64_t h = 0xcbf29ce484222325ULL;  // FNV-1a, 64 bits
  auto mix = [&h](const std::string& text) {
    for (const char c : text) {
      h ^= static_cast<unsigned char>(c);
      h *= 0x100000001b3ULL;
    }
  };
  mix(sweep_text);
  mix(std::string(1, '\0'));  // "ab" + "c" is not "a" + "bc"
  mix(model_text);
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

std::vector<bondgraph::SweepRow> read_checkpoint(const std::filesystem::path& path,
                                                 const std::string& identity,
                                                 const bondgraph::SweepPlan& plan,
                                                 std::size_t columns,
                                                 std::uintmax_t& complete_bytes) {
  const std::string file = path.string();
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(file + ": cannot open the checkpoint");
  std::vector<bondgraph::SweepRow> rows;
  std::vector<bool> seen(plan.size(), false);
  complete_bytes = 0;
  std::string line;
  std::size_t number = 0;
  while (std::getline(in, line)) {
    ++number;
    const bool complete = !in.eof();  // a last line without its newline was cut short
    const std::string where = file + ":" + std::to_string(number);
    Json j;
    try {
      if (!bondgraph::json_depth_error(line, where).empty()) throw Error("too deep");
      j = Json::parse(line);
    } catch (const std::exception&) {  // a JSON error, or nested too deep to be ours
      if (!complete) break;
      throw Error(where + ": error: not a line of a sweep checkpoint");
    }
    if (!complete) break;  // whole JSON but no newline: not known to be the whole row
    if (number == 1) {
      if (!j.is_object() || j.value("format", "") != kFormat || j.value("version", 0) != 1)
        throw Error(file + ": error: not a sweep checkpoint (" + kFormat + ", version 1)");
      const std::string theirs = j.value("identity", "");
      if (theirs != identity) {
        throw Error(file + ": error: the checkpoint is of another sweep (identity " + theirs +
                    "; this sweep file and model give " + identity +
                    "): the sweep file or the model changed since it was written; remove it, or "
                    "run without --resume to start over");
      }
      if (j.value("cases", std::size_t{0}) != plan.size() ||
          j.value("columns", std::size_t{0}) != columns)
        throw Error(file + ": error: the checkpoint's cases or columns are not this sweep's");
    } else {
      bondgraph::SweepRow row;
      try {
        row.index = j.at("case").get<std::size_t>();
        row.ok = j.at("ok").get<bool>();
        if (row.index >= plan.size()) throw Error("a case out of range");
        if (row.ok) {
          for (const Json& v : j.at("values")) {
            row.values.push_back(v.is_string() ? std::strtod(v.get<std::string>().c_str(), nullptr)
                                               : v.get<double>());
          }
          if (row.values.size() != columns) throw Error("the wrong number of values");
        } else {
          row.error = j.at("error").get<std::string>();
          row.values.assign(columns, std::nan(""));
        }
      } catch (const std::exception& e) {
        throw Error(where + ": error: not a row of this sweep's checkpoint (" + e.what() + ")");
      }
      if (seen[row.index])
        throw Error(where + ": error: case " + std::to_string(row.index) +
                    " is in the checkpoint twice");
      seen[row.index] = true;
      row.point = plan.point(row.index);
      rows.push_back(std::move(row));
    }
    complete_bytes += line.size() + 1;
  }
  if (number == 0 || complete_bytes == 0)
    throw Error(file + ": error: the checkpoint is empty (not even its first line)");
  std::sort(
      rows.begin(), rows.end(),
      [](const bondgraph::SweepRow& a, const bondgraph::SweepRow& b) { return a.index < b.index; });
  return rows;
}

CheckpointWriter::CheckpointWriter(std::filesystem::path path, const std::string& identity,
                                   const bondgraph::SweepPlan& plan, std::size_t columns,
                                   std::uintmax_t resume_at)
    : path_(std::move(path)) {
  if (resume_at > 0) {
    std::error_code ec;
    std::filesystem::resize_file(path_, resume_at, ec);  // a line cut short goes
    if (!ec) file_ = std::fopen(path_.c_str(), "ab");
    return;
  }
  file_ = std::fopen(path_.c_str(), "wb");
  if (file_ == nullptr) return;
  const Json header = {{"format", kFormat},
                       {"version", 1},
                       {"identity", identity},
                       {"cases", plan.size()},
                       {"columns", columns}};
  const std::string text = header.dump() + "\n";
  failed_ =
      std::fwrite(text.data(), 1, text.size(), file_) != text.size() || std::fflush(file_) != 0;
}

CheckpointWriter::~CheckpointWriter() {
  if (file_ != nullptr) std::fclose(file_);
}

void CheckpointWriter::add(const bondgraph::SweepRow& row) {
  if (!ok()) return;
  Json j;
  j["case"] = row.index;
  j["ok"] = row.ok;
  if (row.ok) {
    Json values = Json::array();
    for (const double v : row.values) values.push_back(value_json(v));
    j["values"] = std::move(values);
  } else {
    j["error"] = row.error;
  }
  const std::string text = j.dump(-1, ' ', false, Json::error_handler_t::replace) + "\n";
  failed_ =
      std::fwrite(text.data(), 1, text.size(), file_) != text.size() || std::fflush(file_) != 0;
}

void CheckpointWriter::remove() {
  if (file_ != nullptr) std::fclose(file_);
  file_ = nullptr;
  std::error_code ec;
  std::filesystem::remove(path_, ec);
}

}  // namespace bgsim
