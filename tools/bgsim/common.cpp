#include "common.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iostream>
#include <stdexcept>
#include <streambuf>

#include <unistd.h>

#include "bondgraph/causality.hpp"
#include "bondgraph/diagnostic.hpp"
#include "interrupt.hpp"

namespace bgsim {

bool Arguments::declares(const std::string& name) const {
  return std::find(declared.begin(), declared.end(), name) != declared.end();
}

std::optional<std::string> Arguments::value(const std::string& name) const {
  if (!declares(name))
    throw std::logic_error("bgsim: the command reads --" + name + ", undeclared");
  std::optional<std::string> v;
  for (const auto& [key, text] : values) {
    if (key == name) v = text;  // the last one wins, as with --set
  }
  if (v) return v;
  for (const auto& [key, text] : defaults) {
    if (key == name) return text;
  }
  return std::nullopt;
}

bool Arguments::flag(const std::string& name) const {
  if (!declares(name))
    throw std::logic_error("bgsim: the command reads --" + name + ", undeclared");
  return std::find(flags.begin(), flags.end(), name) != flags.end();
}

std::optional<double> Arguments::number(const std::string& name) const {
  const auto text = value(name);
  if (!text) return std::nullopt;
  return parse_quantity(*text, "--" + name);
}

double parse_quantity(const std::string& text, const std::string& what) {
  return read_quantity(text, what).value;
}

Quantity read_quantity(const std::string& text, const std::string& what) {
  // A number with an optional unit ("100", "100km/h", "100 [km/h]") or an expression of numbers
  // ("2 * 60 [s]"), read by the model language itself, so that the command line and .bg files
  // agree on every unit and every operator.
  if (std::any_of(text.begin(), text.end(), [](unsigned char c) { return std::iscntrl(c) != 0; })) {
    throw UsageError{what + ": a control character in '" + bondgraph::printable(text) + "'"};
  }
  const char* begin = text.c_str();
  char* end = nullptr;
  const double x = std::strtod(begin, &end);
  std::string unit(end);
  unit.erase(std::remove_if(unit.begin(), unit.end(),
                            [](unsigned char c) { return std::isspace(c) != 0; }),
             unit.end());
  if (end != begin && unit.empty() && std::isfinite(x)) return {x, std::nullopt};
  // Read as a parameter's value, which may not bring the range of a param statement with it.
  for (std::size_t i = 0; i < text.size();) {
    std::size_t j = i;
    while (j < text.size() && (std::isalnum(static_cast<unsigned char>(text[j])) != 0 || text[j] == '_'))
      ++j;
    if (text.compare(i, j - i, "in") == 0 && j - i == 2)
      throw UsageError{what + ": '" + text + "' is a value, not a range"};
    i = j == i ? i + 1 : j;
  }
  const auto read = [&](const std::string& value) {
    bondgraph::SourceManager sources;
    const bondgraph::Model m =
        bondgraph::parse_model("bondgraph 1\nparam value = " + value + "\n", what, sources);
    Quantity q{m.graph.parameters().front().value, std::nullopt};
    q.unit = bondgraph::quantity_dimension(m, "value");
    return q;
  };
  if (end != begin && !unit.empty() && unit.front() != '[' &&
      unit.find_first_of("[]") == std::string::npos) {
    try {  // "100km/h"
      return read(std::string(begin, static_cast<std::size_t>(end - begin)) + " [" + unit + "]");
    } catch (const bondgraph::Error&) {
      // Not a unit after all ("0/0"): read as an expression below.
    }
  }
  try {
    return read(text);
  } catch (const bondgraph::ModelError& e) {
    const std::string& first = e.diagnostics().front().message;
    // A value that reads but is not a number (0/0, 1e300 * 1e300) is wrong as it would be in
    // the model's file: an error (exit 1), not a usage mistake.
    if (first.find("is not finite") != std::string::npos) {
      const auto value = first.rfind(" (");
      throw bondgraph::Error("bgsim: error: " + what + ": '" + text + "' is not a finite number" +
                             (value == std::string::npos ? "" : first.substr(value)));
    }
    // The language's account of a statement it cannot read speaks of statements; the text
    // was a value.
    const bool statement = first.starts_with("unexpected text; a statement is");
    throw UsageError{what + ": cannot read '" + text +
                     "' as a number with a unit (like 100km/h or 2.5 [m])" +
                     (statement ? std::string() : ": " + first)};
  }
}

AtomicFile::AtomicFile(const std::filesystem::path& given) {
  namespace fs = std::filesystem;
  std::error_code ec;
  // A symbolic link is written through: its target gets the text, the link stays a link.
  path_ = given;
  if (fs::is_symlink(fs::symlink_status(given, ec))) {
    const fs::path target = fs::weakly_canonical(given, ec);
    if (!ec) path_ = target;
  }
  // A file that exists keeps its permissions (a 0600 model stays 0600).
  const fs::file_status before = fs::status(path_, ec);
  existed_ = !ec && fs::exists(before);
  permissions_ = before.permissions();
  // A device, a FIFO or a socket (-o /dev/null, a pipe) is written straight: renaming a
  // temporary over it would replace the device with a regular file.
  direct_ = existed_ && !fs::is_regular_file(before) && !fs::is_directory(before);
  tmp_ = direct_ ? path_ : fs::path(path_.string() + ".tmp" + std::to_string(::getpid()));
  if (!direct_) register_temporary(tmp_);  // before it exists: an interrupt removes it
  file_ = std::fopen(tmp_.c_str(), "wb");
  if (file_ != nullptr) std::setvbuf(file_, nullptr, _IOFBF, std::size_t{1} << 16);
}

AtomicFile::~AtomicFile() {
  if (file_ != nullptr) {
    std::fclose(file_);
    std::error_code ignored;
    if (!direct_) std::filesystem::remove(tmp_, ignored);
  }
  if (!direct_) unregister_temporary(tmp_);
}

void AtomicFile::write(std::string_view text) {
  if (file_ == nullptr || failed_ || text.empty()) return;
  if (std::fwrite(text.data(), 1, text.size(), file_) != text.size()) failed_ = true;
}

bool AtomicFile::commit() {
  namespace fs = std::filesystem;
  if (file_ == nullptr) return false;
  const bool written = !failed_ && std::fflush(file_) == 0 && std::ferror(file_) == 0;
  const bool closed = std::fclose(file_) == 0;
  file_ = nullptr;
  std::error_code ec;
  if (direct_) return written && closed;
  if (!written || !closed) {
    fs::remove(tmp_, ec);
    return false;
  }
  if (existed_) fs::permissions(tmp_, permissions_, fs::perm_options::replace, ec);
  fs::rename(tmp_, path_, ec);
  if (ec) {
    std::error_code ignored;
    fs::remove(tmp_, ignored);
  }
  return !ec;
}

// Writes `text` to `path` through a temporary file in the same folder and a rename, so that a
// failure never leaves a half-written file where a good one was expected.
bool write_atomically(const std::filesystem::path& given, const std::string& text) {
  AtomicFile out(given);
  out.write(text);
  return out.commit();
}

int emit(const std::string& text, const std::optional<std::string>& file) {
  if (!file || *file == "-") {  // `-o -`: stdout, as everywhere
    std::cout << text;
    return 0;
  }
  if (!write_atomically(*file, text)) {
    std::cerr << "bgsim: error: cannot write '" << *file << "'\n";
    return 4;
  }
  return 0;
}

namespace {

// An ostream over a stdio stream, without a copy of what passes through.
class FileBuffer : public std::streambuf {
 public:
  explicit FileBuffer(std::FILE* f) : file_(f) { setp(buffer_, buffer_ + sizeof buffer_); }
  FileBuffer(const FileBuffer&) = delete;
  FileBuffer& operator=(const FileBuffer&) = delete;
  ~FileBuffer() override { sync(); }
  int sync() override { return drain() ? 0 : -1; }

 protected:
  int_type overflow(int_type c) override {
    if (!drain()) return traits_type::eof();
    if (!traits_type::eq_int_type(c, traits_type::eof())) {
      *pptr() = traits_type::to_char_type(c);
      pbump(1);
    }
    return traits_type::not_eof(c);
  }
  std::streamsize xsputn(const char* s, std::streamsize n) override {
    if (n >= static_cast<std::streamsize>(sizeof buffer_)) {
      if (!drain()) return 0;
      return static_cast<std::streamsize>(std::fwrite(s, 1, static_cast<std::size_t>(n), file_));
    }
    return std::streambuf::xsputn(s, n);
  }

 private:
  bool drain() {
    const auto size = static_cast<std::size_t>(pptr() - pbase());
    const bool ok = size == 0 || std::fwrite(pbase(), 1, size, file_) == size;
    setp(buffer_, buffer_ + sizeof buffer_);
    return ok;
  }
  std::FILE* file_;
  char buffer_[1 << 16];
};

}  // namespace

int emit_stream(const std::function<bool(std::ostream&)>& write,
                const std::optional<std::string>& file) {
  if (!file || *file == "-") {  // `-o -`: stdout, as everywhere
    std::cout.flush();
    bool ok = false;
    {
      FileBuffer buffer(stdout);
      std::ostream out(&buffer);
      ok = write(out);
      out.flush();
    }
    std::fflush(stdout);
    (void)ok;  // as emit(): what reaches stdout is the reader's to check
    return 0;
  }
  AtomicFile target(*file);
  bool ok = target.ok();
  if (ok) {
    FileBuffer buffer(target.stream());
    std::ostream out(&buffer);
    ok = write(out);
    out.flush();
    ok = ok && !out.fail();
  }
  if (!ok || !target.commit()) {
    std::cerr << "bgsim: error: cannot write '" << *file << "'\n";
    return 4;
  }
  return 0;
}

char* write_number(char* first, char* last, double x, int precision) {
  const std::to_chars_result r =
      precision > 0 ? std::to_chars(first, last, x, std::chars_format::general, precision)
                    : std::to_chars(first, last, x);
  return r.ptr;
}

int precision_option(const Arguments& a) {
  const auto text = a.value("precision");
  if (!text) return 0;
  int digits = 0;
  const char* end = text->data() + text->size();
  const auto [ptr, ec] = std::from_chars(text->data(), end, digits);
  if (ec != std::errc() || ptr != end || digits < 1 || digits > 17) {
    throw UsageError{"--precision takes a number of significant digits from 1 to 17, got '" +
                     *text + "'"};
  }
  return digits;
}

const std::string& standard_input(std::uintmax_t max_bytes) {
  static std::optional<std::string> text;  // read once: --speed reads the model twice
  if (!text) {
    std::string all;
    char buffer[65536];
    std::size_t n = 0;
    while ((n = std::fread(buffer, 1, sizeof buffer, stdin)) > 0) {
      all.append(buffer, n);
      if (all.size() > max_bytes) {
        throw bondgraph::ModelError({{bondgraph::Severity::kError,
                                      "the model on stdin is larger than " +
                                          std::to_string(max_bytes) +
                                          " bytes (--limit file-bytes=N raises it)",
                                      {},
                                      {}}});
      }
    }
    text = std::move(all);
  }
  return *text;
}

bondgraph::Model load_model_argument(const std::string& path, bondgraph::SourceManager& sources,
                                     const bondgraph::ParseOptions& options) {
  if (path != "-") return bondgraph::load_model(path, sources, options);
  return bondgraph::parse_model(standard_input(options.limits.max_file_bytes), "<stdin>", sources,
                                options);
}

std::optional<bondgraph::Model> load(const Options& o, bondgraph::SourceManager& sources) {
  if (o.positional.size() != 1) throw UsageError{"expected exactly one MODEL file"};
  try {
    bondgraph::Model m = load_model_argument(o.positional[0], sources, o.parse);
    std::cerr << sources.render(m.warnings);
    return m;
  } catch (const bondgraph::ModelError& e) {
    std::cerr << sources.render(e.diagnostics());
    return std::nullopt;
  }
}

// Causality with its diagnostics printed; nothing when it has conflicts.
std::optional<bondgraph::CausalityResult> causality(const bondgraph::BondGraph& g,
                                                    const bondgraph::SourceManager& sources) {
  bondgraph::CausalityResult r = bondgraph::assign_causality(g);
  std::cerr << sources.render(r.diagnostics(g));
  if (r.has_conflicts()) return std::nullopt;
  return r;
}

std::optional<Derived> derive(const Options& o) {
  bondgraph::SourceManager sources;
  auto model = load(o, sources);
  if (!model) return std::nullopt;
  const auto r = causality(model->graph, sources);
  if (!r) return std::nullopt;
  bondgraph::DerivationOptions d;
  d.outputs = model->outputs;
  try {
    bondgraph::EquationSystem system = bondgraph::derive_equations(model->graph, *r, d);
    return Derived{std::move(*model), std::move(system), std::move(sources)};
  } catch (const bondgraph::ModelError& e) {  // an output the equations cannot give, ...
    std::cerr << sources.render(e.diagnostics());
    return std::nullopt;
  }
}

bool apply_speed_option(const std::string& path, const std::string& value,
                        bondgraph::ParseOptions& parse) {
  const double speed = parse_quantity(value, "--speed");
  if (!(speed > 0.0)) throw UsageError{"--speed must be positive, got '" + value + "'"};
  bondgraph::SourceManager sources;
  std::optional<bondgraph::Model> model;
  try {
    model = load_model_argument(path, sources, parse);
  } catch (const bondgraph::Error&) {
    return true;  // the model's own errors: the command's load reports them
  }
  std::vector<std::pair<std::string, std::string>> set;
  try {
    set = bondgraph::road_speed_overrides(*model, speed);
  } catch (const bondgraph::ModelError& e) {
    std::vector<bondgraph::Diagnostic> errors = e.diagnostics();
    for (bondgraph::Diagnostic& d : errors) d.message = "--speed: " + d.message;
    std::cerr << sources.render(errors);
    return false;
  } catch (const bondgraph::Error& e) {
    std::cerr << "bgsim: error: --speed: " << path << ": " << e.what() << "\n";
    return false;
  }
  for (const auto& [name, text] : set) {
    for (const auto& [key, given] : parse.overrides) {
      if (key == name)
        throw UsageError{"--speed sets '" + name + "' (the speed of the model's road), which --set " +
                         name + "=" + given + " sets too: give one of them"};
    }
    parse.overrides.emplace_back(name, text);
  }
  return true;
}

std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t comma = std::min(text.find(',', start), text.size());
    if (comma > start) out.push_back(text.substr(start, comma - start));
    start = comma + 1;
  }
  return out;
}

}  // namespace bgsim
