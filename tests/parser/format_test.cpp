#include "bondgraph/format.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <random>
#include <sstream>

#include <doctest/doctest.h>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/parser.hpp"
#include "test_util.hpp"

using namespace bondgraph;
namespace fs = std::filesystem;

namespace {

using bondgraph::test::read_file;

using bondgraph::test::kSource;


std::string format(const std::string& text) {
  SourceManager sources;
  try {
    return format_model(text, "m.bg", sources);
  } catch (const ModelError& e) {
    FAIL(sources.render(e.diagnostics()));
    throw;
  }
}

std::string format_errors(const std::string& text) {
  SourceManager sources;
  try {
    (void)format_model(text, "m.bg", sources);
  } catch (const ModelError& e) {
    return sources.render(e.diagnostics());
  }
  return "";
}

template <typename Matrix>
void print_matrix(std::ostream& o, const char* name, const Matrix& m) {
  o << name << " " << m.rows() << "x" << m.cols() << ":";
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    for (Eigen::Index j = 0; j < m.cols(); ++j) o << " " << m(i, j);
  }
  o << "\n";
}

// Everything a model is, without where it was written: the graph (parameters and their values,
// elements with their laws and hints, bonds), outputs, signals, initial states, simulation
// settings, and the equation system derived from it (states, inputs and outputs by name, A B C D
// when linear, the explicit equations or the assignment program).
std::string fingerprint(const Model& m) {
  std::ostringstream o;
  o << std::setprecision(17);
  o << "format " << m.format_version << "\n";
  for (const Parameter& p : m.graph.parameters())
    o << "param " << p.name << " = " << p.value << "\n";
  for (const Element& e : m.graph.elements()) {
    o << "element " << e.name << " kind " << static_cast<int>(e.kind) << " parameter "
      << e.parameter.to_string() << " law " << static_cast<int>(e.law.form) << " "
      << e.law.expression.to_string() << " hint " << static_cast<int>(e.hint.strength)
      << e.hint.sets_effort << "\n";
  }
  for (const Bond& b : m.graph.bonds()) {
    o << "bond " << b.name << " " << b.tail << "." << port_name(b.tail_port) << " -> " << b.head
      << "." << port_name(b.head_port) << " hint " << static_cast<int>(b.hint.strength)
      << b.hint.sets_effort << "\n";
  }
  for (const OutputRequest& r : m.outputs) {
    o << "output " << r.name << " " << static_cast<int>(r.kind) << " " << r.target << " "
      << r.expression.to_string() << "\n";
  }
  for (const Signal& s : m.signals) {
    o << "signal " << s.name << " " << static_cast<int>(s.kind) << " " << s.expression.to_string()
      << " " << s.source << " road " << s.road.road_class << static_cast<int>(s.road.convention)
      << " " << s.road.length_m << " " << s.road.harmonics << " " << s.road.waviness << " "
      << s.road.n_min << " " << s.road.n_max << " " << s.road.seed << " speed " << s.speed << "\n";
  }
  for (const auto& [name, value] : m.initial) o << "init " << name << " = " << value << "\n";
  const SimulationSettings& sim = m.simulation;
  o << "simulate " << sim.t_end << " " << sim.dt << " " << sim.solver << " " << sim.rtol << " "
    << sim.atol << "\n";
  const CausalityResult c = assign_causality(m.graph);
  o << "causality " << to_string(c.classification) << ", " << c.num_states() << " states\n";
  if (c.has_conflicts()) return o.str();
  try {
    DerivationOptions d;
    d.outputs = m.outputs;
    const EquationSystem s = derive_equations(m.graph, c, d);
    for (const auto& x : s.states()) o << "state " << x.name << "\n";
    for (const auto& u : s.inputs()) o << "input " << u.name << "\n";
    for (const auto& y : s.outputs()) o << "output " << y.name << "\n";
    for (const auto& [name, value] : s.parameter_values()) o << "value " << name << "\n";
    if (s.is_linear()) {
      const LinearModel& l = s.linear();
      print_matrix(o, "A", l.A);
      print_matrix(o, "B", l.B);
      print_matrix(o, "C", l.C);
      print_matrix(o, "D", l.D);
    }
    if (s.has_explicit_form()) {
      for (const Expr& f : s.explicit_state_equations()) o << "f " << f.to_string() << "\n";
      for (const Expr& g : s.explicit_outputs()) o << "g " << g.to_string() << "\n";
    } else {
      for (const Assignment& a : s.program()) o << a.name << " := " << a.value.to_string() << "\n";
    }
  } catch (const Error& e) {
    o << "derivation error: " << e.what() << "\n";
  }
  return o.str();
}

// The messages of the errors a parse gives, without their locations (formatting moves lines).
std::vector<std::string> messages(const ModelError& e) {
  std::vector<std::string> out;
  for (const Diagnostic& d : e.diagnostics()) out.push_back(d.message);
  return out;
}

std::vector<fs::path> models_under(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (entry.is_regular_file() && entry.path().extension() == ".bg") out.push_back(entry.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

TEST_CASE("fmt: every model in the repository formats to the identical model, idempotently") {
  std::vector<fs::path> files = models_under(kSource / "models");
  const std::size_t repository_models = files.size();
  for (const fs::path& p : models_under(kSource / "tests" / "parser")) files.push_back(p);
  REQUIRE(repository_models >= 10);
  std::size_t compared = 0;
  for (std::size_t k = 0; k < files.size(); ++k) {
    const fs::path& path = files[k];
    // Sanitized: every repository model, every other test model (each is parsed four times).
    if (k >= repository_models && !test::in_sample(k - repository_models, 2)) continue;
    CAPTURE(path.string());
    const std::string text = read_file(path);
    // Formatted text is parsed under the original's name, so that includes resolve alike.
    const std::string name = path.string();
    SourceManager s1;
    std::string canonical;
    try {
      canonical = format_model(text, name, s1);
    } catch (const ModelError& e) {
      // Only files with syntax errors may refuse; the repository's own models never do.
      CHECK_MESSAGE(path.string().find("/tests/parser/") != std::string::npos,
                    s1.render(e.diagnostics()));
      continue;
    }
    SourceManager s2;
    CHECK(format_model(canonical, name, s2) == canonical);  // idempotent
    SourceManager s3;
    SourceManager s4;
    try {
      const Model before = parse_model(text, name, s3);
      std::string after;
      try {
        after = fingerprint(parse_model(canonical, name, s4));
      } catch (const ModelError& e) {
        FAIL("the formatted model does not parse:\n" << s4.render(e.diagnostics()) << canonical);
      }
      CHECK(after == fingerprint(before));
      ++compared;
    } catch (const ModelError& before_error) {
      // A model the parser refuses (tests/parser/fail) is refused alike once formatted.
      REQUIRE(path.string().find("/tests/parser/") != std::string::npos);
      try {
        (void)parse_model(canonical, name, s4);
        FAIL("the formatted model parses, the original does not");
      } catch (const ModelError& after_error) {
        CHECK(messages(after_error) == messages(before_error));
      }
    }
  }
  CHECK(compared >= repository_models + 1);  // the models, and at least blowup.bg
}

TEST_CASE("fmt: any spelling of a repository model formats back to the committed file") {
  // The committed models are canonical; respelling one with blanks the language ignores (runs of
  // spaces and tabs, none beside punctuation, indentation, trailing blanks, extra blank lines,
  // CRLF) must give the committed text back: the canonical form depends on the tokens alone.
  std::mt19937 random(20240601);
  auto chance = [&](int percent) {
    return std::uniform_int_distribution<int>(0, 99)(random) < percent;
  };
  auto blanks = [&]() {
    std::string b;
    const int n = std::uniform_int_distribution<int>(1, 3)(random);
    for (int i = 0; i < n; ++i) b += chance(30) ? '\t' : ' ';
    return b;
  };
  auto punctuation = [](char c) {
    return std::string_view("=+-*/^,()[]:>|").find(c) != std::string_view::npos;
  };
  for (const fs::path& path : models_under(kSource / "models")) {
    CAPTURE(path.string());
    const std::string committed = read_file(path);
    for (int round = 0; round < 4; ++round) {
      std::string respelled;
      const bool crlf = chance(50);
      std::istringstream in(committed);
      std::string line;
      while (std::getline(in, line)) {
        const std::size_t hash = line.find('#');
        const std::string code = line.substr(0, hash);
        const std::string comment = hash == std::string::npos ? "" : line.substr(hash);
        std::string out = chance(20) ? blanks() : "";
        for (std::size_t i = 0; i < code.size(); ++i) {
          if (code[i] != ' ') {
            out += code[i];
            continue;
          }
          const bool optional = (i > 0 && punctuation(code[i - 1])) ||
                                (i + 1 < code.size() && punctuation(code[i + 1]));
          if (!(optional && chance(40))) out += blanks();
        }
        out += comment;
        if (chance(20)) out += blanks();
        respelled += out + (crlf ? "\r\n" : "\n");
        if (line.empty() && chance(50)) respelled += crlf ? "\r\n" : "\n";
      }
      if (chance(50)) respelled += "\n\n";
      CAPTURE(respelled);
      CHECK(format(respelled) == committed);
    }
  }
}

TEST_CASE("fmt: the model comparison sees any change of meaning") {
  // The round trip above compares fingerprints; they must tell apart models a printer could
  // confuse: a number's last digit, a causal stroke, a solver, a sign, an output's expression.
  const std::string base = read_file(kSource / "models" / "examples" / "quarter_car.bg");
  SourceManager s0;
  const std::string reference = fingerprint(parse_model(base, "q.bg", s0));
  for (const auto& change : std::vector<std::pair<std::string, std::string>>{
           {"param ms = 250 [kg]", "param ms = 251 [kg]"},
           {"bond deflection -> damper", "bond deflection ->| damper"},
           {"solver = cvode-bdf", "solver = cvode-adams"},
           {"1 - step(t - 1)", "1 + step(t - 1)"},
           {"der(body_mass) / ms", "der(body_mass) / mu"},
           {"param kt = 160 [kN/m]", "param kt = 160 [N/m]"}}) {
    const auto& [from, to] = change;
    CAPTURE(change.second);
    std::string changed = base;
    const auto at = changed.find(from);
    REQUIRE(at != std::string::npos);
    changed.replace(at, from.size(), to);
    SourceManager s1;
    CHECK(fingerprint(parse_model(changed, "q.bg", s1)) != reference);
  }
}

TEST_CASE("fmt: spacing, tabs, CRLF and trailing blanks are normalised") {
  const std::string messy =
      "\r\n"
      "\t# a model written in a hurry   \r\n"
      "bondgraph    1\r\n"
      "param  ms=4350/2[ kg ]   \r\n"
      "param ks = 16[kN / m]#stiffness\r\n"
      "param cs=1000  [N*s/m]     # damping\r\n"
      "param x = -2^2+a*-b - (-c)/( d + e ) ^ -1 + 2^3^2\r\n"
      "param y =1.05e8+.5 - 1e-3*4350 + 2.e3\r\n"
      "Sf   road=zdot\r\n"
      "0\ttyre\r\n"
      "C  spring=1/ks\r\n"
      "R damper:e=cs*f+c2*f*abs( f )\r\n"
      "I  body:f = p/ms + a * p ^ 3\r\n"
      "TF lever = n\r\n"
      "bond road->tyre ->spring\r\n"
      "bond  b5 :tyre->  lever.p1\r\n"
      "bond lever.p2->|body    fixed\r\n"
      "bond tyre|->damper\r\n"
      "hint   body   integral   preferred\r\n"
      "init spring=1[cm]\r\n"
      "input zdot=0.02*sin( 2*pi*t )*( 1-step(t-1) )\r\n"
      "input z=iso8608( class=C,convention = paper,speed=72[km/h] , seed=1 )\r\n"
      "input zr = delay(z,wheelbase/v)\r\n"
      "input zd = rate( z )\r\n"
      "output cab.acc=der( body )/ms\r\n"
      "output f=effort(b5)+ flow (spring)\r\n"
      "include   \"parts/common.bg\"   # shared\r\n"
      "simulate t_end=10[s],dt = 1 [ms] ,solver=cvode-bdf,rtol=1e-6\r\n"
      "\r\n"
      "\r\n";
  const std::string canonical =
      "# a model written in a hurry\n"
      "bondgraph 1\n"
      "param ms = 4350 / 2 [kg]\n"
      "param ks = 16 [kN/m]  #stiffness\n"
      "param cs = 1000 [N*s/m]  # damping\n"
      "param x = -2^2 + a * -b - (-c) / (d + e)^-1 + 2^3^2\n"
      "param y = 1.05e8 + .5 - 1e-3 * 4350 + 2.e3\n"
      "Sf road = zdot\n"
      "0 tyre\n"
      "C spring = 1 / ks\n"
      "R damper : e = cs * f + c2 * f * abs(f)\n"
      "I body : f = p / ms + a * p^3\n"
      "TF lever = n\n"
      "bond road -> tyre -> spring\n"
      "bond b5: tyre -> lever.p1\n"
      "bond lever.p2 ->| body fixed\n"
      "bond tyre |-> damper\n"
      "hint body integral preferred\n"
      "init spring = 1 [cm]\n"
      "input zdot = 0.02 * sin(2 * pi * t) * (1 - step(t - 1))\n"
      "input z = iso8608(class = C, convention = paper, speed = 72 [km/h], seed = 1)\n"
      "input zr = delay(z, wheelbase / v)\n"
      "input zd = rate(z)\n"
      "output cab.acc = der(body) / ms\n"
      "output f = effort(b5) + flow(spring)\n"
      "include \"parts/common.bg\"  # shared\n"
      "simulate t_end = 10 [s], dt = 1 [ms], solver = cvode-bdf, rtol = 1e-6\n";
  CHECK(format(messy) == canonical);
  CHECK(format(canonical) == canonical);
}

TEST_CASE("fmt: a solver's words are glued at their dashes only (found by the fuzzer)") {
  CHECK(format("bondgraph 1\nsimulate  solver = cvode - bdf,t_end=2\n") ==
        "bondgraph 1\nsimulate solver = cvode-bdf, t_end = 2\n");
  // `b 1` glued would be the one word `b1`: the printer refused the file as an internal error.
  CHECK(format("bondgraph 1\nsimulate{},solver=b 1\n") ==
        "bondgraph 1\nsimulate{}, solver = b 1\n");
}

TEST_CASE("fmt: comments and blank lines are kept, runs of blank lines become one") {
  const std::string messy =
      "# header comment\n"
      "\n"
      "\n"
      "bondgraph 1   # the format\n"
      "\n"
      "\n"
      "\n"
      "   # parameters\n"
      "param m = 1 [kg]        # mass\n"
      "param k = 100 [N/m]\n"
      "#no space after the hash, kept\n"
      "#   a table:   1    2\n"
      "\n"
      "Se F = force # \"quoted\" in a comment\n"
      "1 v\n"
      "\n"
      "\n";
  const std::string canonical =
      "# header comment\n"
      "\n"
      "bondgraph 1  # the format\n"
      "\n"
      "# parameters\n"
      "param m = 1 [kg]  # mass\n"
      "param k = 100 [N/m]\n"
      "#no space after the hash, kept\n"
      "#   a table:   1    2\n"
      "\n"
      "Se F = force  # \"quoted\" in a comment\n"
      "1 v\n";
  CHECK(format(messy) == canonical);
  CHECK(format(canonical) == canonical);
  // A file without a final line break gets one.
  CHECK(format("bondgraph 1\nparam a = 1") == "bondgraph 1\nparam a = 1\n");
}

TEST_CASE("fmt: submodel bodies are indented two spaces, nested instances and all") {
  const std::string messy =
      "bondgraph 1\n"
      "submodel   spring_damper (k,c=1000[N*s/m])   # a parallel pair\n"
      "\n"
      "0 point\n"
      "\t\t1 deflection\n"
      "        C spring=1/k\n"
      "  # the damper\n"
      "    R damper = c\n"
      "bond point->deflection->spring\n"
      "\n"
      "\n"
      "bond deflection->damper\n"
      "port   point\n"
      "\n"
      "end\n"
      "submodel wheel(k,kt,mu)\n"
      "instance  s=spring_damper( k=k , c = 2*k/100 )\n"
      "0 tyre\n"
      "C tyre_spring=1/kt\n"
      "1 hub\n"
      "I mass=mu\n"
      "bond tyre->tyre_spring\n"
      "bond tyre->hub->mass\n"
      "bond hub->s.point\n"
      "port tyre,hub\n"
      "     end   # wheel\n"
      "instance front=wheel(k=375[kN/m],kt=1e6,mu=50)\n"
      "Sf road = zdot\n"
      "input zdot = step(t)\n"
      "bond road->front.tyre\n";
  const std::string canonical =
      "bondgraph 1\n"
      "submodel spring_damper(k, c = 1000 [N*s/m])  # a parallel pair\n"
      "  0 point\n"
      "  1 deflection\n"
      "  C spring = 1 / k\n"
      "  # the damper\n"
      "  R damper = c\n"
      "  bond point -> deflection -> spring\n"
      "\n"
      "  bond deflection -> damper\n"
      "  port point\n"
      "end\n"
      "submodel wheel(k, kt, mu)\n"
      "  instance s = spring_damper(k = k, c = 2 * k / 100)\n"
      "  0 tyre\n"
      "  C tyre_spring = 1 / kt\n"
      "  1 hub\n"
      "  I mass = mu\n"
      "  bond tyre -> tyre_spring\n"
      "  bond tyre -> hub -> mass\n"
      "  bond hub -> s.point\n"
      "  port tyre, hub\n"
      "end  # wheel\n"
      "instance front = wheel(k = 375 [kN/m], kt = 1e6, mu = 50)\n"
      "Sf road = zdot\n"
      "input zdot = step(t)\n"
      "bond road -> front.tyre\n";
  CHECK(format(messy) == canonical);
  CHECK(format(canonical) == canonical);
  // And the two are the same model.
  SourceManager s1;
  SourceManager s2;
  CHECK(fingerprint(parse_model(canonical, "m.bg", s1)) ==
        fingerprint(parse_model(messy, "m.bg", s2)));
}

TEST_CASE("fmt: blocks and braces it does not know yet are formatted by the generic rules") {
  // `for` loops and `{expr}` names are coming to the language; the printer indents any block
  // closed by `end` and keeps braces glued to the names around them.
  const std::string messy =
      "bondgraph 1\n"
      "param N=3\n"
      "for n = 1..N\n"
      "I m{n}=M\n"
      "C k{n}_spring = 1/k{ n+1 }\n"
      "bond v{n}->m{n}\n"
      "for j=1 .. 2\n"
      "R r{n}_{j} = j * 2\n"
      "end\n"
      "end\n";
  const std::string canonical =
      "bondgraph 1\n"
      "param N = 3\n"
      "for n = 1 .. N\n"
      "  I m{n} = M\n"
      "  C k{n}_spring = 1 / k{n + 1}\n"
      "  bond v{n} -> m{n}\n"
      "  for j = 1 .. 2\n"
      "    R r{n}_{j} = j * 2\n"
      "  end\n"
      "end\n";
  CHECK(format(messy) == canonical);
  CHECK(format(canonical) == canonical);
  // A '.' glues names (ports, dotted names), never two numbers into one.
  CHECK(format("bondgraph 1\ninstance a = s(k = 1 . 5, c = x . 5)\nbond m{n} . p1 -> b\n") ==
        "bondgraph 1\ninstance a = s(k = 1 . 5, c = x . 5)\nbond m{n}.p1 -> b\n");
}

TEST_CASE("fmt: a file that does not parse is refused with located diagnostics") {
  CHECK(format_errors("bondgraph 1\nparam a = 2 *\nI m = \nbond a ->\n") ==
        "m.bg:2:14: error: expected an operand: a number, a name, a call or '('\n"
        "  param a = 2 *\n"
        "               ^\n"
        "m.bg:3:7: error: expected an expression\n"
        "  I m = \n"
        "        ^\n"
        "m.bg:4:10: error: expected an element name\n"
        "  bond a ->\n"
        "           ^\n");
  CHECK(
      format_errors("param a = 1\n")
          .find("m.bg:1:1: error: missing format line: a bgsim model starts with 'bondgraph 1'") ==
      0);
  CHECK(format_errors("# only a comment\n").find("m.bg:1:1: error: empty model") == 0);
  CHECK(format_errors("bondgraph 1\nsubmodel s(k)\n  I m = k\n")
            .find("m.bg:2:1: error: 'submodel' has no 'end'") == 0);
  std::string deep = "bondgraph 1\n";
  for (int i = 0; i < 100; ++i) deep += "for i = 1 .. 2\n";
  CHECK(format_errors(deep) ==
        "m.bg:66:1: error: blocks nested more than 64 deep\n  for i = 1 .. 2\n  ^\n");
  CHECK(format_errors("bondgraph 1\nend\n").find("m.bg:2:1: error: 'end' without a block") == 0);
  // A submodel's body is checked too, although it is read only when instantiated.
  CHECK(format_errors("bondgraph 1\nsubmodel s(k)\n  I m = = k\nend\n").find("m.bg:3:9: error:") ==
        0);
  CHECK(format_errors("bondgraph 1\ninstance a = s(k = (1)\n")
            .find("m.bg:2:15: error: '(' is not closed") == 0);
  CHECK(format_errors("bondgraph 1\ninclude \"x.bg\n")
            .find("m.bg:2:14: error: expected a quoted file name") == 0);
}

TEST_CASE("fmt: carriage returns at the end of a comment go with the trailing blanks") {
  // A fuzz find (tests/parser/fuzz_regressions/format_comment_cr.bg): "# x\r\r \n" kept one '\r',
  // which the next run read as a CRLF ending, so the canonical form was not its own.
  SourceManager sources;
  const std::string once =
      format_model("bondgraph 1\n# x\r\r\r \nparam a = 1  # y\r\r\n", "cr.bg", sources);
  CHECK(once == "bondgraph 1\n# x\nparam a = 1  # y\n");
  CHECK(format_model(once, "cr.bg", sources) == once);
}
