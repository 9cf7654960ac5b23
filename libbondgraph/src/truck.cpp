#include "bondgraph/truck.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <optional>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/simulation.hpp"
#include "bondgraph/suggest.hpp"

namespace bondgraph {

namespace {

using Json = nlohmann::json;

// Reads one JSON object strictly: every key must be known, required keys present, values typed.
// A value as a message quotes it: its JSON, cut to a line's worth.
std::string brief(const Json& v) {
  std::string text = v.dump();
  if (text.size() <= 60) return text;
  std::size_t cut = 57;
  while (cut > 0 && (static_cast<unsigned char>(text[cut]) & 0xC0) == 0x80) --cut;  // UTF-8
  return text.substr(0, cut) + "...";
}

class ObjectReader {
 public:
  ObjectReader(const Json& j, std::string path, const std::string& file,
               std::vector<std::string> keys)
      : j_(j), path_(std::move(path)), file_(file), keys_(std::move(keys)) {
    if (!j_.is_object()) fail("expected an object");
    for (const auto& item : j_.items()) {
      if (std::find(keys_.begin(), keys_.end(), item.key()) != keys_.end()) continue;
      std::string msg = "unknown key '" + item.key() + "'";
      if (auto m = closest_match(item.key(), keys_)) msg += "; did you mean '" + *m + "'?";
      std::string known;
      for (const auto& k : keys_) known += (known.empty() ? "" : ", ") + k;
      throw Error(prefix() + msg + " (known keys: " + known + ")");
    }
  }

  [[nodiscard]] bool has(const std::string& key) const { return j_.contains(key); }

  [[nodiscard]] const Json& at(const std::string& key) const {
    if (!has(key)) throw Error(prefix() + "missing required key '" + key + "'");
    return j_.at(key);
  }

  [[nodiscard]] double number(const std::string& key) const {
    const Json& v = at(key);
    if (!v.is_number()) throw Error(where(key) + "expected a number, got " + brief(v));
    const double x = v.get<double>();
    if (!std::isfinite(x)) throw Error(where(key) + "expected a finite number");
    return x;
  }
  [[nodiscard]] double number(const std::string& key, double fallback) const {
    return has(key) ? number(key) : fallback;
  }
  [[nodiscard]] double positive(const std::string& key) const {
    const double x = number(key);
    if (!(x > 0.0)) throw Error(where(key) + "expected a positive number, got " + brief(at(key)));
    return x;
  }
  [[nodiscard]] double non_negative(const std::string& key, double fallback) const {
    if (!has(key)) return fallback;
    const double x = number(key);
    if (!(x >= 0.0))
      throw Error(where(key) + "expected zero or a positive number, got " + brief(at(key)));
    return x;
  }
  [[nodiscard]] std::string text(const std::string& key) const {
    const Json& v = at(key);
    if (!v.is_string()) throw Error(where(key) + "expected a string, got " + brief(v));
    return v.get<std::string>();
  }
  [[nodiscard]] std::string text(const std::string& key, const std::string& fallback) const {
    return has(key) ? text(key) : fallback;
  }
  [[nodiscard]] int integer(const std::string& key, int fallback, int lo, int hi) const {
    if (!has(key)) return fallback;
    const Json& v = at(key);
    if (!v.is_number_integer() || v.get<long long>() < lo || v.get<long long>() > hi) {
      throw Error(where(key) + "expected an integer from " + std::to_string(lo) + " to " +
                  std::to_string(hi) + ", got " + brief(v));
    }
    return static_cast<int>(v.get<long long>());
  }
  [[nodiscard]] std::string where(const std::string& key) const {
    return file_ + ": " + (path_.empty() ? "" : path_ + ".") + key + ": ";
  }
  [[noreturn]] void fail(const std::string& msg) const { throw Error(prefix() + msg); }
  [[nodiscard]] std::string prefix() const {
    return file_ + ": " + (path_.empty() ? "" : path_ + ": ");
  }
  [[nodiscard]] const std::string& path() const { return path_; }

 private:
  const Json& j_;
  std::string path_;
  const std::string& file_;
  std::vector<std::string> keys_;
};

const std::vector<std::string> kDampingKeys = {"eta", "mu_I", "E", "zeta1"};

// The damping object: exactly one of eta, mu_I with E, or zeta1. η from zeta1 needs the beam:
// with_damping resolves it.
TruckSpec::Damping read_damping(const ObjectReader& damping) {
  const int given =
      (damping.has("eta") ? 1 : 0) + (damping.has("mu_I") ? 1 : 0) + (damping.has("zeta1") ? 1 : 0);
  if (given != 1)
    throw Error(damping.prefix() + "give exactly one of 'eta' [s], 'mu_I' with 'E', or 'zeta1'");
  if (damping.has("E") && !damping.has("mu_I"))
    throw Error(damping.prefix() + "'E' is only used with 'mu_I'");
  TruckSpec::Damping d;
  if (damping.has("eta")) {
    d.given = TruckSpec::Damping::Given::kEta;
    d.eta = damping.non_negative("eta", 0.0);
  } else if (damping.has("mu_I")) {
    d.given = TruckSpec::Damping::Given::kMuIWithE;
    d.mu_I = damping.non_negative("mu_I", 0.0);
    d.E = damping.positive("E");
  } else {
    d.given = TruckSpec::Damping::Given::kZeta1;
    d.zeta1 = damping.non_negative("zeta1", 0.0);
  }
  return d;
}

// A name usable in a .bg file and unique among the spec's points.
void check_name(const std::string& name, const std::string& where, std::set<std::string>& seen) {
  const bool ok = !name.empty() &&
                  (std::isalpha(static_cast<unsigned char>(name[0])) != 0 || name[0] == '_') &&
                  std::all_of(name.begin(), name.end(), [](char c) {
                    return std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '_';
                  });
  if (!ok)
    throw Error(where + "'" + name +
                "' is not a name (letters, digits, '_', not starting with a digit)");
  static const std::set<std::string> reserved = {"bounce", "pitch", "road", "speed", "t",   "pi",
                                                 "L",      "M",     "J",    "EI",    "eta", "xG",
                                                 "r",      "E",     "mu_I", "zeta1"};
  // The generated model's own parameters: m1, k1, s1, beta1L, sigma1, kappa1, phi1_x, ritz1_x, ...
  auto numbered = [&](const char* prefix) {
    const std::size_t n = std::char_traits<char>::length(prefix);
    return name.size() > n && name.compare(0, n, prefix) == 0 &&
           std::isdigit(static_cast<unsigned char>(name[n])) != 0;
  };
  // The system's own variables are e_B, f_B (bond B), p_X, q_X (storage X) and der_...: a point
  // named f_b1 would name its input after bond b1's flow, which the model then reads instead.
  const bool variable = name.rfind("e_", 0) == 0 || name.rfind("f_", 0) == 0 ||
                        name.rfind("p_", 0) == 0 || name.rfind("q_", 0) == 0 ||
                        name.rfind("der_", 0) == 0;
  const bool generated = numbered("beta") || numbered("sigma") || numbered("kappa") ||
                         numbered("phi") || numbered("ritz") || numbered("s") ||
                         name.rfind("x_", 0) == 0 || name.rfind("xi_", 0) == 0 || variable;
  if (reserved.count(name) != 0 || name.rfind("mode", 0) == 0 || generated) {
    throw Error(where + "'" + name + "' is reserved for the generated model" +
                (variable ? " (e_, f_, p_, q_ and der_ begin the names of its variables)" : "") +
                "; choose another name");
  }
  if (!seen.insert(name).second) throw Error(where + "the name '" + name + "' is used twice");
}

void read_road(const ObjectReader& r, TruckSpec::Road& road) {
  const std::string type = r.text("type", "iso8608");
  if (type == "iso8608") {
    road.kind = TruckSpec::Road::Kind::kIso8608;
    const std::string cls = r.text("class", "A");
    if (cls.size() != 1 || cls[0] < 'A' || cls[0] > 'H')
      throw Error(r.where("class") + "expected a letter from A to H");
    road.iso.road_class = cls[0];
    const std::string convention = r.text("convention", "paper");
    if (convention != "paper" && convention != "mean") {
      throw Error(r.where("convention") +
                  "expected 'paper' (class upper bound) or 'mean' (ISO class mean)");
    }
    road.iso.convention =
        convention == "paper" ? RoadSpec::Convention::kPaper : RoadSpec::Convention::kMean;
    road.iso.length_m = r.has("length") ? r.positive("length") : road.iso.length_m;
    road.iso.harmonics = r.integer("harmonics", road.iso.harmonics, 1, 1000000);  // the language's bound
    road.iso.waviness = r.number("waviness", road.iso.waviness);
    road.iso.n_min = r.non_negative("n_min", 0.0);
    road.iso.n_max = r.non_negative("n_max", 0.0);
    road.iso.seed = static_cast<std::uint64_t>(r.integer("seed", 1, 0, 2147483647));
    try {  // the generated model's iso8608(...) is checked the same way: say so here
      const RoadProfile check(road.iso);
      (void)check;
    } catch (const Error& e) {
      std::string why = e.what();
      if (why.rfind("error: ", 0) == 0) why = why.substr(7);
      r.fail(why);
    }
  } else if (type == "sine") {
    road.kind = TruckSpec::Road::Kind::kSine;
    road.amplitude = r.has("amplitude") ? r.positive("amplitude") : road.amplitude;
    road.frequency_hz = r.has("frequency_hz") ? r.positive("frequency_hz") : road.frequency_hz;
  } else {
    throw Error(r.where("type") + "expected 'iso8608' or 'sine', got '" + type + "'");
  }
  if (r.has("speed_kmh")) road.speed = r.positive("speed_kmh") / 3.6;
}

// Fixed, locale-independent formatting: the generated file must be byte-identical everywhere.
std::string num(double x, int digits = 12) {
  if (x == 0.0) return "0";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", digits, x);
  // A product of parameters near double's limits (eta 1e300 times k_n) must not become "inf".
  if (!std::isfinite(x)) {
    throw Error(std::string("error: the spec's numbers overflow: the generated model would hold ") +
                buf + "; the parameters are out of the range of double precision");
  }
  return buf;
}

// The shortest of 12 to 17 significant digits that reads back as x: a spec's values as written
// (2.95, not 2.9500000000000002), and any other double to its last bit.
std::string exact(double x) {
  for (int digits = 12; digits < 17; ++digits) {
    std::string s = num(x, digits);
    if (std::strtod(s.c_str(), nullptr) == x) return s;
  }
  return num(x, 17);
}

std::string fixed(double x, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, x == 0.0 ? 0.0 : x);
  return buf;
}

}  // namespace

TruckSpec parse_truck_spec(std::string_view text, const std::string& file_name) {
  if (std::string deep = json_depth_error(text, file_name); !deep.empty()) throw Error(deep);
  Json j;
  try {
    j = Json::parse(text.begin(), text.end());
  } catch (const Json::parse_error& e) {
    throw Error(json_error(text, file_name, e.what(), e.byte));
  } catch (const Json::exception& e) {  // a number out of range
    throw Error(json_error(text, file_name, e.what(), 0));
  }
  TruckSpec spec;
  spec.source = file_name;
  const ObjectReader top(j, "", file_name,
                         {"name", "beam", "damping", "suspensions", "loads", "outputs", "road",
                          "simulation", "description"});
  spec.name = top.text("name");
  if (spec.name.empty()) throw Error(top.where("name") + "expected a non-empty name");
  // The name heads the generated file as a comment: a line break would end the comment early.
  if (std::any_of(spec.name.begin(), spec.name.end(),
                  [](char c) { return std::iscntrl(static_cast<unsigned char>(c)) != 0; })) {
    throw Error(top.where("name") + "a control character (a line break, a tab, ...) in the name");
  }
  const ObjectReader beam(top.at("beam"), "beam", file_name,
                          {"length", "mass", "pitch_inertia", "EI", "radius_of_gyration", "theory",
                           "modes", "normalization", "cg", "support", "extra_ritz_shapes"});
  spec.beam.length = beam.positive("length");
  spec.beam.mass = beam.positive("mass");
  spec.pitch_inertia = beam.positive("pitch_inertia");
  spec.beam.EI = beam.positive("EI");
  spec.beam.radius_of_gyration = beam.non_negative("radius_of_gyration", 0.0);
  try {
    spec.beam.theory = parse_beam_theory(beam.text("theory", "euler-bernoulli"));
    spec.normalization = parse_shape_normalization(beam.text("normalization", "length"));
  } catch (const Error& e) {
    throw Error(beam.prefix() + std::string(e.what()).substr(7));  // drop "error: "
  }
  if (spec.beam.theory == BeamTheory::kRayleigh && !beam.has("radius_of_gyration")) {
    throw Error(beam.prefix() + "theory 'rayleigh' needs 'radius_of_gyration'");
  }
  spec.modes = beam.integer("modes", 3, 0, 100);
  spec.beam.extra_ritz_shapes =
      beam.integer("extra_ritz_shapes", spec.beam.extra_ritz_shapes, 0, 100);
  if (beam.has("extra_ritz_shapes") && spec.beam.theory != BeamTheory::kRayleigh)
    throw Error(beam.where("extra_ritz_shapes") +
                "sets the Rayleigh-Ritz basis: only with theory 'rayleigh'");
  spec.cg = beam.number("cg", spec.beam.length / 2.0);
  spec.cg_at_midspan = !beam.has("cg");
  if (spec.cg < 0.0 || spec.cg > spec.beam.length)
    throw Error(beam.where("cg") + "must lie on the beam, 0 to length");
  if (beam.has("support") && beam.text("support") != "free-free") {
    throw Error(beam.where("support") +
                "only 'free-free' is implemented (the chassis is a free beam on springs); got '" +
                beam.text("support") + "'");
  }

  const TruckSpec::Damping damping =
      read_damping(ObjectReader(top.at("damping"), "damping", file_name, kDampingKeys));

  std::set<std::string> names;
  auto on_beam = [&](const ObjectReader& r) {
    const double x = r.number("x");
    if (x < 0.0 || x > spec.beam.length)
      throw Error(r.where("x") + "must lie on the beam, 0 to " + num(spec.beam.length) + " m");
    return x;
  };
  const Json& suspensions = top.at("suspensions");
  // An empty list is a bare (free-floating) beam: no road, rigid modes at zero frequency.
  if (!suspensions.is_array()) throw Error(top.where("suspensions") + "expected an array");
  for (std::size_t i = 0; i < suspensions.size(); ++i) {
    const ObjectReader r(suspensions[i], "suspensions[" + std::to_string(i) + "]", file_name,
                         {"name", "x", "k", "c", "unsprung_mass", "tyre_k", "tyre_c"});
    TruckSpec::Suspension s;
    s.name = r.text("name");
    check_name(s.name, r.where("name"), names);
    s.x = on_beam(r);
    s.k = r.positive("k");
    s.c = r.number("c");
    if (s.c < 0.0) throw Error(r.where("c") + "expected zero or a positive number");
    if (r.has("unsprung_mass")) s.unsprung_mass = r.positive("unsprung_mass");
    if (r.has("tyre_k")) s.tyre_k = r.positive("tyre_k");
    if (r.has("tyre_c")) s.tyre_c = r.non_negative("tyre_c", 0.0);
    if (s.unsprung_mass.has_value() != s.tyre_k.has_value()) {
      throw Error(r.prefix() +
                  "'unsprung_mass' and 'tyre_k' go together (a wheel on a tyre spring); give both "
                  "or neither");
    }
    if (s.tyre_c && !s.tyre_k)
      throw Error(r.where("tyre_c") + "needs 'tyre_k' and 'unsprung_mass'");
    spec.suspensions.push_back(s);
  }
  std::stable_sort(spec.suspensions.begin(), spec.suspensions.end(),
                   [](const auto& a, const auto& b) { return a.x < b.x; });
  if (top.has("loads")) {
    const Json& loads = top.at("loads");
    if (!loads.is_array()) throw Error(top.where("loads") + "expected an array");
    for (std::size_t i = 0; i < loads.size(); ++i) {
      const ObjectReader r(loads[i], "loads[" + std::to_string(i) + "]", file_name,
                           {"name", "x", "force"});
      TruckSpec::Load l;
      l.name = r.text("name");
      check_name(l.name, r.where("name"), names);
      l.x = on_beam(r);
      l.force = r.number("force");
      spec.loads.push_back(l);
    }
  }
  if (top.has("outputs")) {
    const Json& outputs = top.at("outputs");
    if (!outputs.is_array()) throw Error(top.where("outputs") + "expected an array");
    for (std::size_t i = 0; i < outputs.size(); ++i) {
      const ObjectReader r(outputs[i], "outputs[" + std::to_string(i) + "]", file_name,
                           {"name", "x"});
      TruckSpec::Point p;
      p.name = r.text("name");
      check_name(p.name, r.where("name"), names);
      p.x = on_beam(r);
      spec.outputs.push_back(p);
    }
  }
  if (top.has("road")) {
    const ObjectReader r(top.at("road"), "road", file_name,
                         {"type", "class", "convention", "speed_kmh", "seed", "length", "harmonics",
                          "waviness", "n_min", "n_max", "amplitude", "frequency_hz"});
    read_road(r, spec.road);
  }
  if (top.has("simulation")) {
    const ObjectReader r(top.at("simulation"), "simulation", file_name,
                         {"t_end", "dt", "solver", "rtol", "atol"});
    if (r.has("t_end")) spec.simulation.t_end = r.positive("t_end");
    if (r.has("dt")) spec.simulation.dt = r.positive("dt");
    spec.simulation.solver = r.text("solver", spec.simulation.solver);
    // The generated model names it: it must be one the model language reads.
    if (std::find(kSolverNames.begin(), kSolverNames.end(), spec.simulation.solver) ==
        kSolverNames.end()) {
      throw Error(r.where("solver") + "unknown solver '" + printable(spec.simulation.solver) +
                  "'; solvers are: " + solver_names());
    }
    if (r.has("rtol")) spec.simulation.rtol = r.positive("rtol");
    if (r.has("atol")) spec.simulation.atol = r.positive("atol");
  }
  try {
    return with_damping(std::move(spec), damping);
  } catch (const Error& e) {
    throw Error(file_name + ": damping: " + std::string(e.what()).substr(7));  // drop "error: "
  }
}

TruckSpec::Damping parse_truck_damping(std::string_view json, const std::string& where) {
  if (std::string deep = json_depth_error(json, where); !deep.empty()) throw Error(deep);
  Json j;
  try {
    j = Json::parse(json.begin(), json.end());
  } catch (const Json::parse_error& e) {
    throw Error(json_error(json, where, e.what(), e.byte));
  } catch (const Json::exception& e) {
    throw Error(json_error(json, where, e.what(), 0));
  }
  return read_damping(ObjectReader(j, "", where, kDampingKeys));
}

TruckSpec with_damping(TruckSpec spec, const TruckSpec::Damping& damping) {
  spec.damping = damping;
  switch (damping.given) {
    case TruckSpec::Damping::Given::kEta: break;
    case TruckSpec::Damping::Given::kMuIWithE: spec.damping.eta = damping.mu_I / damping.E; break;
    case TruckSpec::Damping::Given::kZeta1:
      // ζ_n = η ω_n / 2 on the first flexible mode of this very beam (theory and normalisation).
      if (spec.modes < 1) throw Error("error: 'zeta1' needs at least one flexible mode");
      spec.damping.eta = 2.0 * damping.zeta1 / truck_beam(spec).modes().front().omega;
      break;
  }
  return spec;
}

TruckSpec load_truck_spec(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("error: cannot open '" + path + "'");
  std::stringstream buffer;
  buffer << in.rdbuf();
  return parse_truck_spec(buffer.str(), path);
}

namespace {

// The beam's and the generator's errors ("error: ...") named by the spec they came from.
template <class F>
auto for_spec(const TruckSpec& spec, F&& f) {
  try {
    return f();
  } catch (const Error& e) {
    const std::string what = e.what();
    if (spec.source.empty() || what.rfind("error: ", 0) != 0) throw;
    throw Error(spec.source + ": " + what);
  }
}

std::string generate_text(const TruckSpec& spec) {
  const FreeFreeBeam beam = truck_beam(spec);
  const auto& modes = beam.modes();
  const double eta = spec.damping.eta;
  std::ostringstream o;
  const std::string spec_file = std::filesystem::path(spec.source).filename().string();
  o << "bondgraph 1\n";
  o << "# " << spec.name
    << ": modal (Karnopp) bond graph of a flexible chassis on its suspensions.\n";
  o << "# Generated by `bgsim beam " << (spec_file.empty() ? "SPEC.json" : spec_file)
    << "`; edit the spec and regenerate rather than editing this file.\n";
  o << "#\n";
  o << "# Beam: free-free, " << to_string(spec.beam.theory) << ", L = " << num(spec.beam.length)
    << " m, mass " << num(spec.beam.mass) << " kg (" << num(spec.beam.mass / spec.beam.length)
    << " kg/m), EI = " << num(spec.beam.EI) << " N m^2";
  if (spec.beam.theory == BeamTheory::kRayleigh)
    o << ", radius of gyration " << num(spec.beam.radius_of_gyration) << " m";
  o << ".\n";
  o << "# Rigid modes: bounce (mass M) and pitch about xG = " << num(spec.cg)
    << " m (inertia J).\n";
  o << "# Mode shapes normalised by '" << to_string(spec.normalization) << "'";
  if (spec.normalization == ShapeNormalization::kLength)
    o << " (integral of W^2 over the beam = L)";
  o << ".\n";
  o << "# Structural (Kelvin-Voigt) damping: eta = mu_I/E = " << num(eta) << " s, ";
  switch (spec.damping.given) {
    case TruckSpec::Damping::Given::kEta: o << "given as eta"; break;
    case TruckSpec::Damping::Given::kMuIWithE:
      o << "from mu_I = " << num(spec.damping.mu_I) << " Pa s and E = " << num(spec.damping.E)
        << " Pa";
      break;
    case TruckSpec::Damping::Given::kZeta1:
      o << "from zeta_1 = " << num(spec.damping.zeta1) << " on mode 1";
      break;
  }
  o << "; R_n = eta k_n, zeta_n = eta omega_n / 2.\n#\n";
  if (!modes.empty()) {
    o << "# At the spec's values (the model computes them from its parameters):\n";
    o << "# mode   f_n [Hz]      m_n [kg]       k_n [N/m]        R_n [N s/m]      zeta_n\n";
    for (const FlexibleMode& m : modes) {
      char line[200];
      std::snprintf(line, sizeof line, "#  %2d   %-12s  %-13s  %-15s  %-15s  %s\n", m.index,
                    fixed(m.frequency_hz(), 4).c_str(), num(m.modal_mass, 8).c_str(),
                    num(m.modal_stiffness, 8).c_str(), num(eta * m.modal_stiffness, 8).c_str(),
                    num(eta * m.omega / 2.0, 6).c_str());
      o << line;
    }
    o << "#\n";
  }

  struct Point {
    std::string name;
    double x;
    const char* role;
  };
  std::vector<Point> points;
  for (const auto& s : spec.suspensions) points.push_back({s.name, s.x, "suspension"});
  for (const auto& l : spec.loads) points.push_back({l.name, l.x, "load"});
  for (const auto& p : spec.outputs) points.push_back({p.name, p.x, "output point"});
  if (!modes.empty()) {
    o << "# Mode shapes W_n(x) at the points, at the spec's values:\n#          ";
    for (const Point& p : points) {
      char cell[64];
      std::snprintf(cell, sizeof cell, " %14s", (p.name + "(" + num(p.x, 6) + ")").c_str());
      o << cell;
    }
    o << "\n";
    for (const FlexibleMode& m : modes) {
      char head[32];
      std::snprintf(head, sizeof head, "#   mode %-2d", m.index);
      o << head;
      for (const Point& p : points) {
        char cell[64];
        std::snprintf(cell, sizeof cell, " %14s", fixed(beam.shape(m.index, p.x), 6).c_str());
        o << cell;
      }
      o << "\n";
    }
  }

  // Parameters. Every number below that depends on them is written as an expression of them, so
  // that `--set` of any of them gives the model that a spec edited to that value generates; the
  // Rayleigh-Ritz numbers, which depend on L and r in no closed form, are the exception (L and r
  // are then read by nothing, and the parser warns at any --set of them).
  const bool ritz = spec.beam.theory == BeamTheory::kRayleigh && spec.beam.radius_of_gyration > 0.0;
  const bool rayleigh = spec.beam.theory == BeamTheory::kRayleigh;
  o << "\nparam L = " << exact(spec.beam.length) << " [m]";
  if (ritz)
    o << "  # read by nothing: the Rayleigh-Ritz numbers below hold for this L and r only; "
         "regenerate from the spec to change either";
  o << "\n";
  o << "param M = " << exact(spec.beam.mass) << " [kg]  # bounce: the whole frame\n";
  o << "param J = " << exact(spec.pitch_inertia) << " [kg*m^2]  # pitch inertia about xG\n";
  o << "param EI = " << exact(spec.beam.EI) << " [N*m^2]\n";
  if (rayleigh) {
    o << "param r = " << exact(spec.beam.radius_of_gyration)
      << " [m]  # radius of gyration; read by nothing: regenerate from the spec to change it\n";
  }
  switch (spec.damping.given) {
    case TruckSpec::Damping::Given::kEta:
      o << "param eta = " << exact(eta) << " [s]  # structural damping mu_I/E; 0 is undamped\n";
      break;
    case TruckSpec::Damping::Given::kMuIWithE:
      o << "param mu_I = " << exact(spec.damping.mu_I) << " [Pa*s]\n";
      o << "param E = " << exact(spec.damping.E) << " [Pa]\n";
      o << "param eta = mu_I / E [s]  # structural damping; 0 is undamped\n";
      break;
    case TruckSpec::Damping::Given::kZeta1:
      o << "param zeta1 = " << exact(spec.damping.zeta1) << "  # damping ratio of mode 1\n";
      o << "param eta = 2 * zeta1 / sqrt(k1 / m1) [s]  # structural damping mu_I/E: zeta_n = "
           "eta omega_n / 2\n";
      break;
  }
  // xG follows L where the spec leaves it at mid-length, as a spec with another L would. Only
  // the points' arms read it: a bare beam has none.
  const bool any_point = !spec.suspensions.empty() || !spec.loads.empty() || !spec.outputs.empty();
  if (any_point && spec.cg_at_midspan && spec.cg == spec.beam.length / 2.0 && !ritz)
    o << "param xG = L / 2 [m]  # the centre of mass, the pitch axis: mid-length\n";
  else if (any_point)
    o << "param xG = " << exact(spec.cg) << " [m]  # the centre of mass, the pitch axis\n";
  if (!spec.suspensions.empty())
    o << "param speed = " << exact(spec.road.speed * 3.6) << " [km/h]\n";

  struct Placed {
    std::string name;
    double x;
  };
  std::vector<Placed> placed;
  for (const auto& s : spec.suspensions) placed.push_back({s.name, s.x});
  for (const auto& l : spec.loads) placed.push_back({l.name, l.x});
  for (const auto& p : spec.outputs) placed.push_back({p.name, p.x});
  if (!placed.empty()) {
    o << "\n# Positions from the front end. Moving a point moves its pitch arm and its mode "
         "shapes, and\n"
         "# moving an axle the road's delay to it; on the beam only (its mode shapes end there).\n";
    for (const Placed& p : placed)
      o << "param x_" << p.name << " = " << exact(p.x) << " [m] in 0 .. L\n";
  }

  if (!spec.suspensions.empty()) {
    o << "\n# The road. Its height under the front axle is 'road'; each axle takes its velocity, "
         "the\n"
         "# later axles delayed by their distance behind the first over the speed.\n";
    const auto& first = spec.suspensions.front();
    if (spec.road.kind == TruckSpec::Road::Kind::kIso8608) {
      const RoadSpec& r = spec.road.iso;
      o << "input road = iso8608(class = " << r.road_class
        << ", convention = " << (r.convention == RoadSpec::Convention::kPaper ? "paper" : "mean")
        << ", speed = speed, seed = " << r.seed << ", length = " << num(r.length_m);
      if (r.harmonics != 0) o << ", harmonics = " << r.harmonics;  // 0: the language's default
      if (r.waviness != 2.0) o << ", waviness = " << num(r.waviness);
      if (r.n_min > 0.0) o << ", n_min = " << num(r.n_min);
      if (r.n_max > 0.0) o << ", n_max = " << num(r.n_max);
      o << ")\n";
    } else {
      o << "param sine_amplitude = " << num(spec.road.amplitude) << " [m]\n";
      o << "param sine_frequency = " << num(spec.road.frequency_hz) << " [Hz]\n";
      o << "# Paper Eqs. 39-40: road velocity A w sin(w t), w = 2 pi f, so the height is A (1 - "
           "cos w t).\n";
      o << "input road = sine_amplitude * (1 - cos(2 * pi * sine_frequency * t))\n";
    }
    o << "input " << first.name << " = rate(road)\n";
    for (std::size_t i = 1; i < spec.suspensions.size(); ++i) {
      const auto& s = spec.suspensions[i];
      o << "param " << s.name << "_lag = x_" << s.name << " - x_" << first.name
        << " [m]  # behind '" << first.name << "'\n";
      o << "input " << s.name << " = delay(" << first.name << ", " << s.name << "_lag / speed)\n";
    }
  }

  o << "\n# Rigid modes. The zero-stiffness C elements only integrate the velocity, so that\n"
       "# displacements can be output; they exert no force.\n";
  o << "I bounce = M\n1 bounce_v\nC bounce_disp : e = 0 * q\n";
  o << "bond bounce_v -> bounce\nbond bounce_v -> bounce_disp\n";
  o << "I pitch = J\n1 pitch_v\nC pitch_disp : e = 0 * q\n";
  o << "bond pitch_v -> pitch\nbond pitch_v -> pitch_disp\n";

  // The flexible modes' shapes in the 'length' normalisation (∫W² dx = L); the spec's
  // normalisation is the scale s_n on top of it, written as an expression.
  // (The Rayleigh-Ritz solution of 100 modes takes about 0.05 s: solved again only when needed.)
  std::optional<FreeFreeBeam> length_normalised;
  if (spec.normalization != ShapeNormalization::kLength)
    length_normalised.emplace(spec.beam, spec.modes, ShapeNormalization::kLength);
  const FreeFreeBeam& base = length_normalised ? *length_normalised : beam;
  const Eigen::MatrixXd& coefficients = base.coefficients();
  const int basis = ritz ? static_cast<int>(coefficients.rows()) - 2 : spec.modes;
  // sigma_m and 1 - sigma_m of Euler-Bernoulli shape m, as the library evaluates them.
  auto sigmas = [&](int m) {
    const std::string b = "beta" + std::to_string(m) + "L";
    o << "param sigma" << m << " = (cosh(" << b << ") - cos(" << b << ")) / (sinh(" << b
      << ") - sin(" << b << "))\n";
    o << "param sigma" << m << "c = (cos(" << b << ") - sin(" << b << ") - exp(-" << b
      << ")) / (sinh(" << b << ") - sin(" << b << "))  # 1 - sigma" << m << "\n";
  };
  // Euler-Bernoulli shape m at the argument beta_m x: cosh + cos - sigma (sinh + sin), its
  // hyperbolic part as (sigma_c e^(b x) + (1 + sigma) e^(-b x)) / 2, which does not cancel.
  auto eb_shape = [](int m, const std::string& arg) {
    const std::string s = "sigma" + std::to_string(m);
    return "(" + s + "c * exp(" + arg + ") + (1 + " + s + ") * exp(-" + arg + ")) / 2 + cos(" +
           arg + ") - " + s + " * sin(" + arg + ")";
  };
  const char* scale_note = nullptr;
  switch (spec.normalization) {
    case ShapeNormalization::kLength: break;
    case ShapeNormalization::kUnitMass:
      scale_note = "s_n scales the shape so that m_n = 1 kg ('mass' normalisation)";
      break;
    case ShapeNormalization::kUnitEnd:
      scale_note = "s_n scales the shape so that W_n(0) = 1 ('end' normalisation)";
      break;
  }
  if (!modes.empty() && !ritz) {
    o << "\n# Flexible modes (Euler-Bernoulli, free-free). betanL is the n-th root of cos(x) "
         "cosh(x) = 1;\n"
         "# the shape W_n(x) = cosh(b x) + cos(b x) - sigman (sinh(b x) + sin(b x)), b = betanL "
         "/ L,\n"
         "# has the integral of W_n^2 over the beam L and of W_n''^2 betanL^4 / L^3: modal mass "
         "M and\n"
         "# stiffness EI betanL^4 / L^3";
    if (scale_note != nullptr) o << ", times sn^2, where " << scale_note;
    o << ".\n";
  }
  if (ritz && !any_point) {
    o << "\n# Flexible modes (Rayleigh beam, by Rayleigh-Ritz, for L = " << exact(spec.beam.length)
      << " m and r = " << exact(spec.beam.radius_of_gyration)
      << " m): m_n = mu_n M and k_n = kappa_n EI.\n";
  }
  if (ritz && any_point) {
    o << "\n# Flexible modes (Rayleigh beam, by Rayleigh-Ritz). Each shape W_n is a combination "
         "of 1, x and\n"
         "# the Euler-Bernoulli shapes phi_1 .. phi_"
      << basis << " (below), its coefficients the solution for L = " << exact(spec.beam.length)
      << " m\n# and r = " << exact(spec.beam.radius_of_gyration)
      << " m; so are the numbers in m_n = mu_n M and k_n = kappa_n EI. EI, M, eta, J, the\n"
         "# positions, loads and suspensions can be set; L and r cannot: regenerate from the "
         "spec.\n";
    if (scale_note != nullptr) o << "# " << scale_note << ".\n";
    o << "# Basis shape m: phi_m(x) = cosh(b x) + cos(b x) - sigmam (sinh(b x) + sin(b x)), b = "
         "betam,\n"
         "# betamL the m-th root of cos(x) cosh(x) = 1 and betam = betamL / L at the spec's L.\n";
    for (int m = 1; m <= basis; ++m) {
      const double bl = free_free_root(m);
      o << "param beta" << m << "L = " << exact(bl) << "\n";
      o << "param beta" << m << " = " << exact(bl / spec.beam.length) << " [1/m]\n";
      sigmas(m);
    }
  }

  for (const FlexibleMode& m : modes) {
    const std::string n = std::to_string(m.index);
    const FlexibleMode& b = base.modes()[static_cast<std::size_t>(m.index - 1)];
    o << "\n# Flexible mode " << n << ": f = " << fixed(m.frequency_hz(), 4)
      << " Hz undamped, zeta = " << num(eta * m.omega / 2.0, 6) << " (at the spec's values).\n";
    // m_n and k_n in the 'length' normalisation, then scaled by s_n^2.
    std::string mass = "M", stiffness = "EI * beta" + n + "L^4 / L^3";
    if (ritz) {
      const double mu = b.modal_mass / spec.beam.mass;
      mass = exact(mu) + " * M";
      o << "param kappa" << n << " = " << exact(b.modal_stiffness / spec.beam.EI) << " [1/m^3]  # k"
        << n << " / EI, for L and r as above\n";
      stiffness = "kappa" + n + " * EI";
    } else {
      o << "param beta" << n << "L = " << exact(free_free_root(m.index)) << "  # root " << n
        << " of cos(x) cosh(x) = 1\n";
      if (any_point) sigmas(m.index);  // read by the shapes at the points only
    }
    switch (spec.normalization) {
      case ShapeNormalization::kLength:
        o << "param m" << n << " = " << mass << " [kg]\n";
        o << "param k" << n << " = " << stiffness << " [N/m]\n";
        break;
      case ShapeNormalization::kUnitMass:
        o << "param m" << n << " = 1 [kg]\n";
        o << "param s" << n << " = sqrt(m" << n << " / " << (ritz ? "(" + mass + ")" : mass)
          << ")\n";
        o << "param k" << n << " = s" << n << "^2 * " << stiffness << " [N/m]\n";
        break;
      case ShapeNormalization::kUnitEnd: {
        // W_n(0) = 2 for the Euler-Bernoulli shape; the Ritz shape's value there is a number.
        const double w0 = ritz ? base.shape(m.index, 0.0) : 2.0;
        o << "param s" << n << " = 1 / " << (ritz ? exact(w0) : std::string("2")) << "\n";
        o << "param m" << n << " = s" << n << "^2 * " << mass << " [kg]\n";
        o << "param k" << n << " = s" << n << "^2 * " << stiffness << " [N/m]\n";
        break;
      }
    }
    if (ritz) {
      // The rigid part c0 + c1 (x - L/2) as (c0 - c1 L/2) + c1 x: the slope carries 1/m.
      o << "param ritz" << n << "_x = " << exact(coefficients(1, m.index - 1)) << " [1/m]  # W" << n
        << "'s slope term\n";
    }
    o << "I mode" << n << " = m" << n << "\n";
    o << "C mode" << n << "_k = 1 / k" << n << "\n";
    o << "R mode" << n << "_r = eta * k" << n << "\n";
    o << "1 mode" << n << "_v\n";
    o << "bond mode" << n << "_v -> mode" << n << "\n";
    o << "bond mode" << n << "_v -> mode" << n << "_k\n";
    o << "bond mode" << n << "_v -> mode" << n << "_r\n";
  }

  // A point's pitch arm and mode shapes W_n(x), as expressions of its position.
  auto shapes = [&](const std::string& name) {
    o << "param " << name << "_arm = x_" << name << " - xG [m]  # x - xG\n";
    if (modes.empty()) return;
    if (!ritz) o << "param xi_" << name << " = x_" << name << " / L  # x / L\n";
    if (ritz) {
      for (int j = 1; j <= basis; ++j) {
        o << "param phi" << j << "_" << name << " = "
          << eb_shape(j, "beta" + std::to_string(j) + " * x_" + name) << "\n";
      }
    }
    for (const FlexibleMode& m : modes) {
      const std::string n = std::to_string(m.index);
      std::string shape;
      if (!ritz) {
        shape = eb_shape(m.index, "beta" + n + "L * xi_" + name);
      } else {
        const auto c = coefficients.col(m.index - 1);
        shape = exact(c(0) - c(1) * spec.beam.length / 2.0) + " + ritz" + n + "_x * x_" + name;
        for (int j = 1; j <= basis; ++j) {
          const double cj = c(j + 1);
          if (cj == 0.0) continue;
          shape += (cj < 0.0 ? " - " : " + ") + exact(std::abs(cj)) + " * phi" + std::to_string(j) +
                   "_" + name;
        }
      }
      if (spec.normalization != ShapeNormalization::kLength) shape = "s" + n + " * (" + shape + ")";
      o << "param W" << n << "_" << name << " = " << shape << "\n";
    }
  };
  // The point's ties to every mode: the TF's p2 side is the point (flow W·U̇), p1 the mode.
  auto ties = [&](const std::string& name) {
    shapes(name);
    o << "TF " << name << "_bounce = 1\nTF " << name << "_pitch = " << name << "_arm\n";
    for (const FlexibleMode& m : modes)
      o << "TF " << name << "_mode" << m.index << " = W" << m.index << "_" << name << "\n";
    o << "bond " << name << "_point -> " << name << "_bounce.p2\nbond " << name
      << "_bounce.p1 -> bounce_v\n";
    o << "bond " << name << "_point -> " << name << "_pitch.p2\nbond " << name
      << "_pitch.p1 -> pitch_v\n";
    for (const FlexibleMode& m : modes) {
      const std::string tf = name + "_mode" + std::to_string(m.index);
      o << "bond " << name << "_point -> " << tf << ".p2\nbond " << tf << ".p1 -> mode" << m.index
        << "_v\n";
    }
  };

  // The suspensions: one submodel per kind in use, one instance per axle. An instance X's
  // elements are X_point, X_spring, ...; its parameters X_k, X_c, ...; X.point is its port.
  const bool any_direct = std::any_of(spec.suspensions.begin(), spec.suspensions.end(),
                                      [](const auto& s) { return !s.unsprung_mass; });
  const bool any_wheel = std::any_of(spec.suspensions.begin(), spec.suspensions.end(),
                                     [](const auto& s) { return s.unsprung_mass.has_value(); });
  if (any_direct) {
    o << "\n# A suspension as the paper's Eqs. 31-32: the road velocity enters at 'point' (the "
         "frame's\n"
         "# attachment, common force); spring and damper in parallel take road minus frame "
         "velocity.\n";
    o << "submodel suspension(k, c)\n";
    o << "  0 point\n  1 deflection\n  C spring = 1 / k\n  R damper = c\n";
    o << "  bond point -> deflection -> spring\n  bond deflection -> damper\n  port point\nend\n";
  }
  if (any_wheel) {
    o << "\n# A suspension with its wheel: the road velocity enters at 'tyre'; tyre spring (and "
         "damper),\n"
         "# wheel mass, then spring and damper in parallel up to 'point' on the frame.\n";
    o << "submodel wheel_suspension(k, c, mu, kt, ct = 0 [N*s/m])\n";
    o << "  0 tyre\n  1 tyre_deflection\n  C tyre_spring = 1 / kt\n  R tyre_damper = ct\n";
    o << "  1 wheel\n  I wheel_mass = mu\n";
    o << "  0 point\n  1 deflection\n  C spring = 1 / k\n  R damper = c\n";
    o << "  bond tyre -> tyre_deflection -> tyre_spring\n  bond tyre_deflection -> tyre_damper\n";
    o << "  bond tyre -> wheel -> wheel_mass\n";
    o << "  bond wheel -> point -> deflection -> spring\n  bond deflection -> damper\n";
    o << "  port tyre, point\nend\n";
  }
  for (const auto& s : spec.suspensions) {
    const std::string& n = s.name;
    o << "\n# Suspension '" << n << "' at x_" << n << " (--set " << n << "_k=..., " << n
      << "_c=... reach its spring and damper).\n";
    o << "Sf " << n << "_road = " << n << "\n";
    if (s.unsprung_mass) {
      o << "instance " << n << " = wheel_suspension(k = " << exact(s.k)
        << " [N/m], c = " << exact(s.c) << " [N*s/m], mu = " << exact(*s.unsprung_mass)
        << " [kg], kt = " << exact(*s.tyre_k) << " [N/m]";
      if (s.tyre_c) o << ", ct = " << exact(*s.tyre_c) << " [N*s/m]";
      o << ")\n";
      o << "bond " << n << "_road -> " << n << ".tyre\n";
    } else {
      o << "instance " << n << " = suspension(k = " << exact(s.k) << " [N/m], c = " << exact(s.c)
        << " [N*s/m])\n";
      o << "bond " << n << "_road -> " << n << ".point\n";
    }
    ties(n);
  }
  for (const auto& l : spec.loads) {
    o << "\n# Load '" << l.name << "' at x_" << l.name << ": a constant force, positive upward.\n";
    o << "param " << l.name << "_force = " << exact(l.force) << " [N]\n";
    o << "Se " << l.name << " = " << l.name << "_force\n0 " << l.name << "_point\n";
    o << "bond " << l.name << " -> " << l.name << "_point\n";
    ties(l.name);
  }

  o << "\n# Outputs: vertical motion of each output point (rigid and flexible parts), the rigid\n"
       "# accelerations and the modal accelerations.\n";
  for (const auto& p : spec.outputs) {
    shapes(p.name);
    std::string acc = "der(bounce) / M + " + p.name + "_arm * der(pitch) / J";
    std::string vel = "flow(bounce) + " + p.name + "_arm * flow(pitch)";
    std::string disp = "state(bounce_disp) + " + p.name + "_arm * state(pitch_disp)";
    for (const FlexibleMode& m : modes) {
      const std::string n = std::to_string(m.index);
      const std::string w = "W" + n + "_" + p.name;
      acc += " + " + w + " * der(mode" + n + ") / m" + n;
      vel += " + " + w + " * flow(mode" + n + ")";
      disp += " + " + w + " * state(mode" + n + "_k)";
    }
    o << "output " << p.name << ".acc = " << acc << "\n";
    o << "output " << p.name << ".vel = " << vel << "\n";
    o << "output " << p.name << ".disp = " << disp << "\n";
  }
  o << "output bounce.acc = der(bounce) / M\n";
  o << "output pitch.acc = der(pitch) / J\n";
  for (const FlexibleMode& m : modes) {
    o << "output mode" << m.index << ".acc = der(mode" << m.index << ") / m" << m.index << "\n";
  }
  const auto& sim = spec.simulation;
  o << "\nsimulate t_end = " << num(sim.t_end) << " [s], dt = " << num(sim.dt)
    << " [s], solver = " << sim.solver << ", rtol = " << num(sim.rtol)
    << ", atol = " << num(sim.atol) << "\n";
  return o.str();
}

}  // namespace

FreeFreeBeam truck_beam(const TruckSpec& spec) {
  return for_spec(spec, [&] { return FreeFreeBeam(spec.beam, spec.modes, spec.normalization); });
}

std::string generate_truck_model(const TruckSpec& spec) {
  return for_spec(spec, [&] { return generate_text(spec); });
}

}  // namespace bondgraph
