// bgsim sweep --resume: the checkpoint file (sweep_checkpoint.hpp).
//
// Format: a JSON object a line. The first (keys in nlohmann's order):
//   {"cases":N,"columns":M,"files":[{"file":NAME,"hash":HEX},...],
//    "format":"bondgraph-sweep-checkpoint","identity":HEX,"version":1}
// then one per finished case, in the order they finished:
//   {"case":I,"ok":true,"values":[...]}  or  {"case":I,"ok":false,"error":TEXT}
// Values are JSON numbers, which read back as the same double (nlohmann writes the shortest
// text that does), or the strings "nan", "inf", "-inf". A case's point is not written: it is
// the plan's, from the case index. "files" (each file the sweep reads, with its own hash) names
// what changed when the identity differs; a checkpoint without it (written before) is read too.

#include "sweep_checkpoint.hpp"

#include <signal.h>
#include <sys/types.h>
#include <unistd.h>

#include <cerrno>
#include <iostream>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <string_view>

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

namespace {

constexpr std::uint64_t kNone = ~std::uint64_t{0};

std::string hex(std::uint64_t h) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

void fnv1a(std::uint64_t& h, std::string_view text) {
  for (const char c : text) {
    h ^= static_cast<unsigned char>(c);
    h *= 0x100000001b3ULL;
  }
}

// One row line of the checkpoint; throws Error with `where`.
bondgraph::SweepRow parse_row(const Json& j, const std::string& where,
                              const bondgraph::SweepPlan& plan, std::size_t columns) {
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
  return row;
}

// What differs between the files of a checkpoint's header and this sweep's.
std::string changed_files(const Json& theirs, const SweepIdentity& ours) {
  if (!theirs.is_array()) return "";
  std::map<std::string, std::string> before;
  for (const Json& f : theirs) {
    if (f.is_object() && f.value("file", "") != "")
      before[f.value("file", "")] = f.value("hash", "");
  }
  std::string changed, added;
  for (const auto& [name, hash] : ours.files) {
    const auto it = before.find(name);
    if (it == before.end()) {
      added += (added.empty() ? "" : ", ") + name;
      continue;
    }
    if (it->second != hash) changed += (changed.empty() ? "" : ", ") + name;
    before.erase(it);
  }
  std::string gone;
  for (const auto& [name, hash] : before) gone += (gone.empty() ? "" : ", ") + name;
  std::string out;
  if (!changed.empty()) out += "; changed since: " + changed;
  if (!added.empty()) out += "; read now, not then: " + added;
  if (!gone.empty()) out += "; read then, not now: " + gone;
  return out;
}

}  // namespace

SweepIdentity sweep_identity(const std::vector<std::pair<std::string, std::string>>& files) {
  SweepIdentity id;
  std::uint64_t h = 0xcbf29ce484222325ULL;  // FNV-1a, 64 bits
  for (std::size_t k = 0; k < files.size(); ++k) {
    if (k > 0) fnv1a(h, std::string_view("\0", 1));  // "ab" + "c" is not "a" + "bc"
    fnv1a(h, files[k].second);
    std::uint64_t own = 0xcbf29ce484222325ULL;
    fnv1a(own, files[k].second);
    id.files.emplace_back(files[k].first, hex(own));
  }
  id.hash = hex(h);
  return id;
}

CheckpointRows::CheckpointRows(std::filesystem::path path, const SweepIdentity& identity,
                               const bondgraph::SweepPlan& plan, std::size_t columns)
    : path_(std::move(path)), plan_(plan), columns_(columns), offset_(plan.size(), kNone) {
  const std::string file = path_.string();
  std::ifstream in(path_, std::ios::binary);
  if (!in) throw Error(file + ": cannot open the checkpoint");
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
      if (theirs != identity.hash) {
        throw Error(file + ": error: the checkpoint is of another sweep (identity " + theirs +
                    "; this sweep file and model give " + identity.hash +
                    "): the sweep file, the model or a file it reads changed since it was "
                    "written" +
                    (j.contains("files") ? changed_files(j.at("files"), identity) : "") +
                    "; remove it, or run without --resume to start over");
      }
      if (j.value("cases", std::size_t{0}) != plan.size() ||
          j.value("columns", std::size_t{0}) != columns)
        throw Error(file + ": error: the checkpoint's cases or columns are not this sweep's");
    } else {
      const bondgraph::SweepRow row = parse_row(j, where, plan, columns);
      if (offset_[row.index] != kNone)
        throw Error(where + ": error: case " + std::to_string(row.index) +
                    " is in the checkpoint twice");
      offset_[row.index] = complete_bytes_;
      ++count_;
    }
    complete_bytes_ += line.size() + 1;
  }
  if (number == 0 || complete_bytes_ == 0)
    throw Error(file + ": error: the checkpoint is empty (not even its first line)");
}

CheckpointRows::~CheckpointRows() {
  if (file_ != nullptr) std::fclose(file_);
  std::free(line_);
}

bool CheckpointRows::has(std::size_t index) const {
  return index < offset_.size() && offset_[index] != kNone;
}

bondgraph::SweepRow CheckpointRows::row(std::size_t index) const {
  const std::string where = path_.string() + ": case " + std::to_string(index);
  if (file_ == nullptr) file_ = std::fopen(path_.c_str(), "rb");
  // The rows are asked for in case order, which is mostly the order they were written in: a
  // seek (which drops the read buffer) only where the next line is not the one asked for.
  if (file_ == nullptr || !has(index) ||
      (offset_[index] != position_ &&
       ::fseeko(file_, static_cast<off_t>(offset_[index]), SEEK_SET) != 0))
    throw Error(where + ": error: cannot read the checkpoint again");
  const ssize_t n = ::getline(&line_, &capacity_, file_);
  if (n <= 0) throw Error(where + ": error: the checkpoint changed while the sweep ran");
  position_ = offset_[index] + static_cast<std::uint64_t>(n);
  Json j;
  try {
    j = Json::parse(line_, line_ + n);
  } catch (const std::exception&) {
    throw Error(where + ": error: the checkpoint changed while the sweep ran");
  }
  bondgraph::SweepRow row = parse_row(j, where, plan_, columns_);
  if (row.index != index)
    throw Error(where + ": error: the checkpoint changed while the sweep ran");
  row.point = plan_.point(index);
  return row;
}

CheckpointWriter::CheckpointWriter(std::filesystem::path path, const SweepIdentity& identity,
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
  Json files = Json::array();
  for (const auto& [name, hash] : identity.files) files.push_back({{"file", name}, {"hash", hash}});
  const Json header = {{"format", kFormat},    {"version", 1},       {"identity", identity.hash},
                       {"cases", plan.size()}, {"columns", columns}, {"files", files}};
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

void remove_stale_temporaries(const std::filesystem::path& target) {
  const std::filesystem::path dir =
      target.has_parent_path() ? target.parent_path() : std::filesystem::path(".");
  const std::string prefix = target.filename().string() + ".tmp";
  std::error_code ec;
  std::vector<std::pair<std::filesystem::path, long>> stale;
  for (std::filesystem::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) continue;
    const std::string digits = name.substr(prefix.size());
    if (digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos ||
        digits[0] == '0')
      continue;  // not ours: TARGET.tmp followed by anything but a process id
    const long pid = std::stol(digits);
    if (pid == static_cast<long>(::getpid())) continue;
    // kill(pid, 0) fails with ESRCH only when no such process exists; EPERM is a live one of
    // another user.
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;
    std::error_code kind;
    if (!std::filesystem::is_directory(it->symlink_status(kind)) || kind) continue;
    stale.emplace_back(target.has_parent_path() ? it->path() : it->path().filename(), pid);
  }
  for (const auto& [path, pid] : stale) {
    std::error_code rm;
    std::filesystem::remove_all(path, rm);
    if (rm) {
      std::cerr << "warning: cannot remove '" << path.string() << "', left by process " << pid
                << " (no longer running): " << rm.message() << "\n";
    } else {
      std::cerr << "note: removed '" << path.string() << "', left by process " << pid
                << ", which is no longer running\n";
    }
  }
}

}  // namespace bgsim
