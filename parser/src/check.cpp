// check(): the elaborated statements one by one, in the order of the model: parameters,
// elements, bonds, hints, outputs, inits, inputs (roads, tables, delays, rates), settings.

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <stdexcept>

#include "bondgraph/suggest.hpp"
#include "checker.hpp"
#include "files.hpp"
#include "csv.hpp"

namespace bondgraph {

Model Checker::run(elaborated::Model model) {
  version_ = model.version;
  overrides_ = std::move(model.overrides);
  instance_ports_ = std::move(model.instance_ports);
  instances_ = std::move(model.instances);
  reads_ = std::move(model.constant_reads);
  param_index_.reserve(
      static_cast<std::size_t>(std::count_if(
          model.statements.begin(), model.statements.end(),
          [](const auto& st) { return std::holds_alternative<elaborated::Param>(st); })),
      param_name());
  // Each statement dropped once taken: the elaborated model and the declarations made from it
  // are never held whole at once.
  while (!model.statements.empty()) {
    elaborated::Statement& st = model.statements.front();
    note_reads(st);
    std::visit([this](auto& s) { on(s); }, st);
    model.statements.pop_front();
  }
  return finish();
}

void Checker::note_reads(const elaborated::Statement& st) {
  auto add = [this](const Expr& e) {
    e.for_each_symbol([this](const std::string& s) { reads_.insert(s); });
  };
  if (const auto* e = std::get_if<elaborated::Element>(&st)) {
    if (e->value) add(*e->value);
    if (e->law) add(*e->law);
    if (e->field) {
      add(e->field->energy);
      for (const auto& row : e->field->matrix)
        for (const Expr& x : row) add(x);
    }
  } else if (const auto* o = std::get_if<elaborated::Output>(&st)) {
    add(o->expression);
  } else if (const auto* i = std::get_if<elaborated::Init>(&st)) {
    add(i->value);
  } else if (const auto* in = std::get_if<std::unique_ptr<elaborated::Input>>(&st)) {
    add((*in)->expression);
    for (const Expr& a : (*in)->arguments) add(a);
    for (const SettingDecl& s : (*in)->settings) add(s.expression);
  } else if (const auto* sim = std::get_if<std::unique_ptr<elaborated::Simulate>>(&st)) {
    for (const SettingDecl& s : (*sim)->settings) add(s.expression);
  }
}

// An --input that nothing reads changes nothing: most likely a misspelt name.
void Checker::warn_unread_command_line_inputs() {
  std::vector<std::string> candidates;  // what the model reads and inputs it defines
  for (const auto& [name, where] : command_line_inputs_) {
    if (reads_.count(name) != 0) continue;
    if (candidates.empty()) {
      candidates.assign(reads_.begin(), reads_.end());
      for (const Signal& s : signals_) candidates.push_back(s.name);
      std::sort(candidates.begin(), candidates.end());  // reads_ is unordered: be deterministic
    }
    std::string msg = "--input " + name + ": no element, input or output reads the signal '" +
                      name + "', so it changes nothing";
    std::vector<std::string> others;  // not the name itself, which the inputs hold
    for (const std::string& c : candidates)
      if (c != name) others.push_back(c);
    if (auto m = suggest(name, others)) msg += "; did you mean '" + *m + "'?";
    warnings_.push_back({Severity::kWarning, std::move(msg), where, {}});
  }
}

void Checker::index_param_reads() {
  param_reads_begin_.clear();
  param_reads_.clear();
  param_reads_begin_.reserve(params_.size() + 1);
  param_reads_begin_.push_back(0);
  for (const ParamDecl& p : params_) {
    p.expression.for_each_symbol([&](const std::string& name) {
      if (const std::size_t j = find_param(name); j != kNoParam)
        param_reads_.push_back(static_cast<std::uint32_t>(j));
    });
    if (param_reads_.size() > std::numeric_limits<std::uint32_t>::max())
      throw std::length_error("the parameters read more than 2^32 names");
    param_reads_begin_.push_back(static_cast<std::uint32_t>(param_reads_.size()));
  }
}

void Checker::warn_unread_parameters() {
  // Read: what the statements read, and what a read parameter's expression reads, in turn.
  std::vector<bool> read(params_.size(), false);
  std::vector<std::size_t> stack;
  auto mark_param = [&](std::size_t k) {
    if (read[k]) return;
    read[k] = true;
    stack.push_back(k);
  };
  auto mark = [&](const std::string& name) {
    if (const std::size_t k = find_param(name); k != kNoParam) mark_param(k);
  };
  for (const std::string& name : reads_) mark(name);
  for (const SettingDecl& s : settings_) {  // --set of a setting may read parameters
    s.expression.for_each_symbol(mark);
  }
  while (!stack.empty()) {
    const std::size_t k = stack.back();
    stack.pop_back();
    for_each_param_read(k, mark_param);
  }
  std::vector<std::size_t> unread;
  for (std::size_t k = 0; k < params_.size(); ++k) {
    // The first declaration of a name is the parameter; a repeated one is an error elsewhere.
    if (!read[k] && params_[k].first) unread.push_back(k);
  }
  if (unread.empty()) return;
  auto set_by_option = [&](const std::string& name) {
    for (const elaborated::Override& o : overrides_) {
      if (o.key == name) return "; --set " + o.key + "=" + o.text + " changes nothing";
    }
    return std::string();
  };
  constexpr std::size_t kTold = 3;
  if (unread.size() <= kTold) {
    for (std::size_t k : unread) {
      const ParamDecl& p = params_[k];
      warnings_.push_back({Severity::kWarning,
                           "parameter '" + p.name + "' is read by nothing (no element, input, "
                           "output, init, setting or parameter in use reads it), so its value "
                           "changes nothing" + set_by_option(p.name),
                           p.location,
                           {}});
    }
    return;
  }
  // The first few by name and line; a file of a million such parameters gets a line, not
  // megabytes. Every --set among them is said, wherever it is: the user typed it.
  constexpr std::size_t kListed = 10;
  std::string list, options;
  for (std::size_t i = 0; i < unread.size(); ++i) {
    const ParamDecl& p = params_[unread[i]];
    if (i < kListed) {
      if (!list.empty()) list += ", ";
      list += "'" + p.name + "' (line " + std::to_string(p.location.line) + ")";
    }
    if (!overrides_.empty()) options += set_by_option(p.name);
  }
  if (unread.size() > kListed) list += " and " + std::to_string(unread.size() - kListed) + " more";
  warnings_.push_back({Severity::kWarning,
                       std::to_string(unread.size()) + " parameters are read by nothing (no "
                       "element, input, output, init, setting or parameter in use reads them), "
                       "so their values change nothing: " + list + options,
                       params_[unread.front()].location,
                       {}});
}

void Checker::on(std::unique_ptr<elaborated::Report>& r) {
  Diagnostic& d = r->diagnostic;
  if (!d.message.empty()) error(std::move(d.message), std::move(d.location), std::move(d.notes));
  // Stopped by a budget: what was not expanded would only add errors about its missing names.
  if (r->stop) throw_if_errors();
}

void Checker::on(elaborated::Param& p) {
  const auto k = static_cast<std::uint32_t>(params_.size());
  params_.push_back({std::move(p.name), std::move(p.expression), p.scale, std::move(p.location),
                     std::nullopt, p.unit, std::nullopt, std::move(p.range), k});
  params_.back().first = param_index_.insert(k, param_name()) == k;  // the first declaration wins
}

void Checker::on(elaborated::Element& e) { elements_.push_back(std::move(e)); }
void Checker::on(std::unique_ptr<elaborated::Bond>& b) {
  bonds_.push_back(std::move(b));
}
void Checker::on(elaborated::Hint& h) { hints_.push_back(std::move(h)); }
void Checker::on(elaborated::Output& o) { outputs_.push_back(std::move(o)); }
void Checker::on(elaborated::Init& i) { inits_.push_back(std::move(i)); }

void Checker::on(std::unique_ptr<elaborated::Simulate>& s) {
  for (SettingDecl& sd : s->settings) settings_.push_back(std::move(sd));
}

void Checker::on(std::unique_ptr<elaborated::Input>& input) {
  const elaborated::Input& in = *input;
  if (in.command_line) command_line_inputs_.emplace_back(in.name, in.location);
  using Form = elaborated::Input::Form;
  Signal sig;
  sig.name = in.name;
  sig.location = in.location;
  // A unit after the value: the scale converts a table's column or an expression to SI.
  double scale = 1.0;
  if (in.has_unit) {
    scale = in.unit_scale;
    sig.unit = in.unit_dimension;
  }
  if (in.has_unit && in.form == Form::kRoad) {
    error("input '" + sig.name +
              "': an iso8608 road is a height in m and takes no unit; scale it in an "
              "expression of another input",
          in.unit_location);
    return;
  }
  if (in.form == Form::kRoad) {
    road_signal(in, sig);
  } else if (in.form == Form::kTable) {
    table_signal(in, sig, scale);
  } else if (in.form == Form::kDelay || in.form == Form::kRate) {
    const bool delay = in.form == Form::kDelay;
    const std::size_t args = in.arguments.size();
    const Expr first = args >= 1 ? in.arguments[0] : Expr(0.0);
    if (args != (delay ? 2U : 1U) || !first.is_symbol()) {
      error(delay ? "delay() takes a signal name and a delay: delay(front, wheelbase / speed)"
                  : "rate() takes one signal name: rate(front)",
            in.call_location);
      return;
    }
    if (in.has_unit) {
      error("input '" + sig.name + "': a " + (delay ? "delayed signal" : "rate") +
                " has the unit of its signal" + (delay ? "" : " per second") +
                "; write the unit where '" + first.name() + "' is defined",
            in.unit_location);
      return;
    }
    sig.kind = delay ? Signal::Kind::kDelay : Signal::Kind::kRate;
    sig.source = first.name();
    if (delay) {
      sig.expression = in.arguments[1];
      for (const std::string& name : sig.expression.symbols()) {
        if (!is_param(name)) {  // the parameters declared so far
          error("delay of '" + sig.name +
                    "': the delay must be an expression of parameters, and '" + name +
                    "' is not a parameter (declared before this line)",
                in.argument_locations[1]);
        }
      }
    }
  } else {
    sig.expression = in.expression;
    if (in.has_unit && scale != 1.0) {
      written_inputs_.emplace(sig.name, sig.expression);
      sig.expression = sig.expression * scale;
    }
  }
  signals_.push_back(std::move(sig));
}

bool Checker::road_setting_fits(const std::string& key, double x, const SourceLocation& where) {
  if (key != "seed" && key != "harmonics") return true;
  // harmonics = 0 would be RoadSpec's "automatic"; the language says that by leaving it out.
  const double least = key == "harmonics" ? 1.0 : 0.0;
  if (x >= least && x == std::floor(x)) return true;
  error("iso8608 " + key + " is a whole number, " + (key == "harmonics" ? "1" : "0") +
            " or more; got " + format_number(x) +
            (key == "harmonics" ? " (leave it out for ISO 8608's band up to 2.83 cycles/m)" : ""),
        where);
  return false;
}

void Checker::apply_road_setting(Signal& sig, const std::string& key, double x) {
  if (key == "speed") sig.speed = x;
  if (key == "seed")
    sig.road.seed = static_cast<std::uint64_t>(std::llround(std::clamp(x, 0.0, 9e18)));
  if (key == "length") sig.road.length_m = x;
  if (key == "harmonics")
    sig.road.harmonics = static_cast<int>(std::llround(std::clamp(x, 0.0, 2e6)));
  if (key == "waviness") sig.road.waviness = x;
  if (key == "n_min") sig.road.n_min = x;
  if (key == "n_max") sig.road.n_max = x;
}

void Checker::road_signal(const elaborated::Input& call, Signal& sig) {
  static const std::vector<std::string> keys = {
      "class", "speed", "seed", "length", "harmonics", "waviness", "n_min", "n_max", "convention"};
  sig.kind = Signal::Kind::kRoad;
  bool has_speed = false;
  for (const elaborated::Setting& setting : call.settings) {
    const std::string& key = setting.name;
    const SourceLocation& where = setting.location;
    std::string text = setting.text;
    text.erase(
        std::remove_if(text.begin(), text.end(), [](char ch) { return ch == ' ' || ch == '\t'; }),
        text.end());
    auto number = [&]() -> std::optional<double> {
      try {
        return setting.expression.evaluate(
                   [this](const std::string& n) { return known_parameter(n); }) *
               setting.scale;
      } catch (const EvaluationError& e) {
        error("iso8608 " + key + ": " + e.what(), where);
        return std::nullopt;
      }
    };
    if (key == "class") {
      if (text.size() != 1 || text[0] < 'A' || text[0] > 'H') {
        error("iso8608 class must be a letter from A to H, got '" + text + "'", where);
        continue;
      }
      sig.road.road_class = text[0];
    } else if (key == "convention") {
      if (text != "paper" && text != "mean") {
        error(
            "iso8608 convention is 'paper' (class upper bound, the paper's reading) or 'mean' (ISO "
            "class mean), got '" +
                text + "'",
            where);
        continue;
      }
      sig.road.convention =
          text == "paper" ? RoadSpec::Convention::kPaper : RoadSpec::Convention::kMean;
    } else if (std::find(keys.begin(), keys.end(), key) != keys.end()) {
      const auto x = number();
      if (!x || !road_setting_fits(key, *x, where)) continue;
      has_speed = has_speed || key == "speed";
      if (key == "speed") {
        sig.speed_parameter.clear();
        if (setting.expression.is_symbol() && setting.scale == 1.0)
          sig.speed_parameter = setting.expression.name();
      }
      apply_road_setting(sig, key, *x);
      pending_road_.push_back(
          {sig.name, key, setting.expression * setting.scale, where, setting.unit});
    } else {
      std::string msg = "iso8608: unknown setting '" + key + "'";
      if (auto m = suggest(key, keys)) msg += "; did you mean '" + *m + "'?";
      error(msg +
                "; settings are: class, speed, seed, length, harmonics, waviness, n_min, n_max, "
                "convention",
            where);
    }
  }
  if (!has_speed)
    error("iso8608 needs the vehicle speed: iso8608(class = A, speed = 100 [km/h])", call.call_location);
  if (has_speed && !(sig.speed > 0.0)) error("iso8608: the speed must be positive", call.call_location);
  validate_road(sig, call.call_location);
}

void Checker::validate_road(const Signal& sig, const SourceLocation& where) {
  try {
    const auto n = static_cast<std::size_t>(road_harmonics(sig.road));  // Error for a bad spec
    road_harmonics_ += n;
    if (road_harmonics_ > limits_.max_road_harmonics) {
      if (!road_harmonics_refused_) {
        road_harmonics_refused_ = true;
        error("iso8608: with this road's " + std::to_string(n) +
                  " harmonics the model's roads have " + std::to_string(road_harmonics_) +
                  ", more than the " + std::to_string(limits_.max_road_harmonics) +
                  " allowed in all (each is summed at every evaluation of its road); give the "
                  "roads fewer harmonics, or raise the limit (ParseLimits::max_road_harmonics, "
                  "bgsim --limit road-harmonics=N)",
              where);
      }
      return;
    }
    const RoadProfile check(sig.road);  // the rest of the spec, generating the harmonics
    (void)check;
  } catch (const Error& e) {
    error(std::string("iso8608: ") + e.what(), where);
  }
}

std::shared_ptr<const CsvData> Checker::read_table_file(const std::string& path,
                                                       const SourceLocation& named_at,
                                                       const Signal& sig) {
  if (const auto it = csv_files_.find(path); it != csv_files_.end()) return it->second;
  std::shared_ptr<const CsvData>& cached = csv_files_[path];  // nullptr until read
  detail::FileText file = detail::read_bounded(path, limits_.max_include_bytes);
  if (!file.refusal.empty()) {
    error("cannot read the table '" + path + "': " + file.refusal +
              (file.too_large ? " (ParseLimits::max_include_bytes, --limit include-bytes=N)" : ""),
          named_at);
    return nullptr;
  }
  std::string text = std::move(file.text);
  sources_.add(path, text);
  std::vector<Diagnostic> found;
  std::optional<CsvData> data = read_csv(text, path, found);
  for (Diagnostic& d : found) {
    d.notes.push_back({Severity::kNote, "in the table of input '" + sig.name + "'", named_at, {}});
    error(std::move(d.message), std::move(d.location), std::move(d.notes));
  }
  if (data) cached = std::make_shared<const CsvData>(std::move(*data));
  return cached;
}

void Checker::table_signal(const elaborated::Input& call, Signal& sig, double to_si) {
  static const std::vector<std::string> keys = {"column", "interpolation", "extrapolate"};
  sig.kind = Signal::Kind::kTable;
  sig.table_file = call.table_file;
  const std::string& name = sig.table_file;
  const SourceLocation& file_at = call.file_location;
  auto interpolation = TimeTable::Interpolation::kLinear;
  auto extrapolation = TimeTable::Extrapolation::kError;
  std::optional<std::string> column_name;
  std::optional<std::size_t> column_number;
  SourceLocation column_at;
  bool ok = true;
  std::set<std::string> seen;
  for (const elaborated::Setting& setting : call.settings) {
    const std::string& key = setting.name;
    const SourceLocation& where = setting.location;
    const bool quoted_value = setting.quoted;
    std::string word = setting.text;
    word.erase(
        std::remove_if(word.begin(), word.end(), [](char ch) { return ch == ' ' || ch == '\t'; }),
        word.end());
    if (std::find(keys.begin(), keys.end(), key) == keys.end()) {
      std::string msg = "table: unknown setting '" + key + "'";
      if (auto m = suggest(key, keys)) msg += "; did you mean '" + *m + "'?";
      error(msg + "; settings are: column, interpolation, extrapolate", where);
      ok = false;
      continue;
    }
    if (!seen.insert(key).second) {
      error("table: the setting '" + key + "' is given twice", where);
      ok = false;
      continue;
    }
    if (key == "column") {
      column_at = where;
      if (quoted_value) {
        column_name = word.substr(1, word.size() - 2);
        continue;
      }
      double x = 0.0;
      try {
        x = setting.expression.evaluate(
                [this](const std::string& n) { return known_parameter(n); }) *
            setting.scale;
      } catch (const EvaluationError&) {
        x = -1.0;  // a name that is not a parameter: said below
      }
      if (!(x >= 1.0 && x <= 1e9 && x == std::floor(x))) {
        error("table column is a quoted header name or a column number (1 is the time), got '" +
                  word + "'",
              where);
        ok = false;
        continue;
      }
      column_number = static_cast<std::size_t>(x);
    } else if (key == "interpolation") {
      if (quoted_value || (word != "linear" && word != "hold")) {
        error("table interpolation is 'linear' (the default) or 'hold', got '" + word + "'", where);
        ok = false;
        continue;
      }
      interpolation =
          word == "hold" ? TimeTable::Interpolation::kHold : TimeTable::Interpolation::kLinear;
    } else {  // extrapolate
      if (quoted_value || (word != "error" && word != "hold" && word != "linear")) {
        error("table extrapolate is 'error' (the default), 'hold' or 'linear', got '" + word + "'",
              where);
        ok = false;
        continue;
      }
      extrapolation = word == "hold"     ? TimeTable::Extrapolation::kHold
                      : word == "linear" ? TimeTable::Extrapolation::kLinear
                                         : TimeTable::Extrapolation::kError;
    }
  }
  if (interpolation == TimeTable::Interpolation::kHold &&
      extrapolation == TimeTable::Extrapolation::kLinear) {
    error("table: extrapolate = linear needs interpolation = linear", call.call_location);
    ok = false;
  }
  // The file, relative to the model file that names it.
  const std::shared_ptr<const CsvData> data = read_table_file(call.table_path, file_at, sig);
  if (!data || !ok) return;
  const std::size_t columns = data->columns.size();
  if (columns < 2) {
    error("table '" + name + "' has one column; the first column is the time, the next the values",
          file_at);
    return;
  }
  if (data->rows < 2) {
    error("table '" + name + "' has " + std::to_string(data->rows) + " row" +
              (data->rows == 1 ? "" : "s") + " of data; a table needs at least 2",
          file_at);
    return;
  }
  std::string names;  // "time, force, torque" or "" without a header
  for (const std::string& h : data->header) names += (names.empty() ? "" : ", ") + h;
  std::size_t column = 1;  // 0-based: the first value column
  if (column_name) {
    if (data->header.empty()) {
      error("table '" + name +
                "' has no header row, so its columns have no names; choose one by number: "
                "column = 2",
            column_at);
      return;
    }
    const auto it = std::find(data->header.begin() + 1, data->header.end(), *column_name);
    if (it == data->header.end()) {
      std::string msg = *column_name == data->header[0]
                            ? "table '" + name + "': '" + *column_name +
                                  "' is the time column; the values are in the columns after it"
                            : "table '" + name + "' has no column '" + *column_name + "'";
      const std::vector<std::string> values(data->header.begin() + 1, data->header.end());
      if (*column_name != data->header[0]) {
        if (auto m = suggest(*column_name, values)) msg += "; did you mean '" + *m + "'?";
      }
      error(msg + " (columns: " + names + ")", column_at);
      return;
    }
    column = static_cast<std::size_t>(it - data->header.begin());
  } else if (column_number) {
    if (*column_number == 1 || *column_number > columns) {
      error("table '" + name + "': column " + std::to_string(*column_number) +
                (*column_number == 1 ? " is the time" : " does not exist") +
                "; the values are in columns 2 to " + std::to_string(columns),
            column_at);
      return;
    }
    column = *column_number - 1;
  } else if (columns > 2) {
    const std::string example =
        data->header.empty() ? "column = 2" : "column = \"" + data->header[1] + "\" or column = 2";
    error("table '" + name + "' has " + std::to_string(columns - 1) + " value columns" +
              (names.empty() ? "" : " (" + names.substr(names.find(", ") + 2) + ")") +
              "; choose one: " + example,
          call.call_location);
    return;
  }
  try {
    std::vector<double> values = data->columns[column];
    if (to_si != 1.0) {
      for (double& v : values) v *= to_si;  // to SI, as the unit after the table says
    }
    sig.table = std::make_shared<const TimeTable>(data->columns[0], std::move(values),
                                                  interpolation, extrapolation);
  } catch (const Error& e) {
    error(e.what(), call.call_location);  // read_csv checked the rows: not expected
  }
}
double Checker::parameter_value(ParamDecl& root) {
  if (root.value) return *root.value;
  // Depth first over the parameters `root` is defined through, on an explicit stack: each is
  // evaluated once every parameter it names has a value, so evaluation never recurses into
  // another parameter and a chain of any length takes no call stack.
  struct Pending {
    ParamDecl* param;
    std::vector<ParamDecl*> reads;  // the parameters its expression names
    std::size_t next = 0;
  };
  std::vector<Pending> stack;
  const auto push = [&](ParamDecl& p) {
    p.evaluating = true;
    Pending pending{&p, {}};
    // A name read twice is pushed twice: the second finds it valued.
    for_each_param_read(p.id, [&](std::size_t k) { pending.reads.push_back(&params_[k]); });
    stack.push_back(std::move(pending));
  };
  push(root);
  try {
    while (!stack.empty()) {
      Pending& top = stack.back();
      if (top.next < top.reads.size()) {
        ParamDecl& read = *top.reads[top.next++];
        if (read.value) continue;
        if (read.evaluating) {
          error("parameter '" + read.name + "' depends on itself", read.location);
          read.value = 0.0;
          continue;
        }
        push(read);
        continue;
      }
      ParamDecl& p = *top.param;
      p.value = p.expression.evaluate([&](const std::string& name) {
        if (const std::size_t k = find_param(name); k != kNoParam)
          return params_[k].value.value_or(0.0);  // valued above
        std::string msg = "parameter '" + p.name + "': unknown name '" + name + "'";
        if (can_suggest()) {
          std::vector<std::string> names;
          for (const ParamDecl& q : params_) names.push_back(q.name);
          if (auto m = suggest(name, names)) msg += "; did you mean '" + *m + "'?";
        }
        error(msg, p.location);
        return 0.0;
      }) * p.scale;
      p.evaluating = false;
      stack.pop_back();
    }
  } catch (...) {
    for (const Pending& pending : stack) pending.param->evaluating = false;
    throw;
  }
  return *root.value;
}

}  // namespace bondgraph
