// The model's signals after parsing: evaluation by name (values and exact rates), the inputs of
// a derived system, initial states, table spans, and the road excitation of frequency-domain
// analysis.

#include <algorithm>
#include <charconv>
#include <cmath>
#include <complex>
#include <functional>
#include <iterator>
#include <optional>
#include <set>
#include <unordered_map>

#include "bondgraph/parser.hpp"
#include "bondgraph/suggest.hpp"
#include "checker.hpp"

namespace bondgraph {

// The tables that do not extrapolate and are read outside their rows by a simulation from t0 to
// t1: every signal is read over [t0, t1], and a delay reads its source over the span it is read
// over, shifted by the delay. In order from the signals nobody reads to the ones they read.
std::vector<Diagnostic> table_span_errors(const std::vector<Signal>& signals,
                                          const std::unordered_map<std::string, double>& params,
                                          double t0, double t1) {
  const std::size_t n = signals.size();
  std::unordered_map<std::string, std::size_t> index;
  for (std::size_t i = 0; i < n; ++i) index.emplace(signals[i].name, i);
  std::vector<std::vector<std::pair<std::size_t, double>>> reads(n);  // signal read, delay
  std::vector<std::size_t> readers(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const Signal& s = signals[i];
    std::set<std::string> names;
    if (s.kind == Signal::Kind::kExpression) names = s.expression.symbols();
    if (!s.source.empty()) names.insert(s.source);
    double delay = 0.0;
    if (s.kind == Signal::Kind::kDelay) {
      try {
        delay = s.expression.evaluate(params);
      } catch (const EvaluationError&) {
        delay = 0.0;  // reported with the delay's own statement
      }
      if (!std::isfinite(delay)) delay = 0.0;
    }
    for (const std::string& name : names) {
      const auto it = index.find(name);
      if (it == index.end() || it->second == i) continue;
      reads[i].emplace_back(it->second, delay);
      ++readers[it->second];
    }
  }
  std::vector<double> lo(n, t0);
  std::vector<double> hi(n, t1);
  std::vector<std::size_t> order;
  for (std::size_t i = 0; i < n; ++i) {
    if (readers[i] == 0) order.push_back(i);
  }
  for (std::size_t q = 0; q < order.size(); ++q) {  // signals in a cycle are never reached
    const std::size_t i = order[q];
    for (const auto& [j, delay] : reads[i]) {
      lo[j] = std::min(lo[j], lo[i] - delay);
      hi[j] = std::max(hi[j], hi[i] - delay);
      if (--readers[j] == 0) order.push_back(j);
    }
  }
  std::vector<Diagnostic> out;
  for (std::size_t i = 0; i < n; ++i) {
    const Signal& s = signals[i];
    if (s.kind != Signal::Kind::kTable || !s.table ||
        s.table->extrapolation() != TimeTable::Extrapolation::kError)
      continue;
    const TimeTable& table = *s.table;
    const double slack = 1e-12 * std::max({1.0, std::abs(lo[i]), std::abs(hi[i])});
    if (lo[i] >= table.t_first() - slack && hi[i] <= table.t_last() + slack) continue;
    std::string message = "input '" + s.name + "': the table '" + s.table_file +
                          "' covers t = " + format_number(table.t_first()) + " .. " +
                          format_number(table.t_last()) + " s, but the simulation ";
    if (lo[i] == t0 && hi[i] == t1) {
      message += "runs over t = " + format_number(t0) + " .. " + format_number(t1) + " s";
    } else {
      message += "(t = " + format_number(t0) + " .. " + format_number(t1) +
                 " s) reads it over t = " + format_number(lo[i]) + " .. " + format_number(hi[i]) +
                 " s through delays";
    }
    message += "; extend the table, shorten the simulation, or choose extrapolate = hold or linear";
    out.push_back({Severity::kError, std::move(message), s.location, {}});
  }
  return out;
}

namespace {

// Evaluates a model's signals by name at a time: values and exact time derivatives.
class SignalBank {
 public:
  SignalBank(const Model& model) {
    for (const Parameter& p : model.graph.parameters()) params_.emplace(p.name, p.value);
    for (const Signal& sig : model.signals) {
      Entry e{sig, std::nullopt, 0.0};
      if (sig.kind == Signal::Kind::kRoad) e.road.emplace(sig.road);
      if (sig.kind == Signal::Kind::kTable && !sig.table)
        throw Error("error: input '" + sig.name + "' is a table input without its table");
      signals_.emplace(sig.name, std::move(e));
    }
    check_depth();
    // Delays are constants of the parameters (the parser checked): evaluate them once, now that
    // every signal is known.
    for (auto& [name, e] : signals_) {
      if (e.signal.kind == Signal::Kind::kDelay) e.delay = evaluate(e.signal.expression, 0.0);
    }
  }

  // Evaluation follows a signal's definition down to t by recursion, one level per input it
  // reads: a chain deeper than this is refused with its length, not left to overflow the stack.
  static constexpr std::size_t kMaxDepth = 1000;

  // The longest chain of inputs under each input, worked out without recursion (the parser
  // refused cycles); throws Error naming the input at the top of a chain that is too long.
  void check_depth() const {
    std::unordered_map<std::string, std::size_t> depth;
    auto deps = [&](const Signal& sig) {
      std::vector<std::string> out;
      if (sig.kind == Signal::Kind::kExpression || sig.kind == Signal::Kind::kDelay) {
        for (const std::string& n : sig.expression.symbols()) {
          if (signals_.count(n) != 0) out.push_back(n);
        }
      }
      if (!sig.source.empty() && signals_.count(sig.source) != 0) out.push_back(sig.source);
      return out;
    };
    for (const auto& [root, unused] : signals_) {
      if (depth.count(root) != 0) continue;
      std::vector<std::pair<std::string, std::vector<std::string>>> stack;
      stack.emplace_back(root, deps(signals_.at(root).signal));
      while (!stack.empty()) {
        auto& [name, pending] = stack.back();
        while (!pending.empty() && depth.count(pending.back()) != 0) pending.pop_back();
        if (pending.empty()) {
          std::size_t d = 1;
          for (const std::string& n : deps(signals_.at(name).signal)) d = std::max(d, depth[n] + 1);
          if (d > kMaxDepth) {
            throw Error("error: input '" + name + "' is defined through a chain of more than " +
                        std::to_string(kMaxDepth) +
                        " inputs, each reading the next; write it through fewer levels");
          }
          depth[name] = d;
          stack.pop_back();
          continue;
        }
        const std::string next = pending.back();
        pending.pop_back();
        if (stack.size() > signals_.size()) break;  // a cycle: the parser reports those
        stack.emplace_back(next, deps(signals_.at(next).signal));
      }
    }
  }

  [[nodiscard]] bool has(const std::string& name) const { return signals_.count(name) != 0; }
  [[nodiscard]] bool has_param(const std::string& name) const { return params_.count(name) != 0; }

  double value(const std::string& name, double t) const {
    const Entry& e = signals_.at(name);
    switch (e.signal.kind) {
      case Signal::Kind::kExpression: return evaluate(e.signal.expression, t);
      case Signal::Kind::kRoad: return e.road->height(e.signal.speed * t);
      case Signal::Kind::kDelay: return value(e.signal.source, t - e.delay);
      case Signal::Kind::kRate: return rate(e.signal.source, t);
      case Signal::Kind::kTable: return e.signal.table->value(t);
    }
    return 0.0;
  }

  double rate(const std::string& name, double t) const {
    const Entry& e = signals_.at(name);
    switch (e.signal.kind) {
      case Signal::Kind::kExpression: return rate_of(e.signal.expression, t);
      case Signal::Kind::kRoad: return e.signal.speed * e.road->slope(e.signal.speed * t);
      case Signal::Kind::kDelay: return rate(e.signal.source, t - e.delay);
      case Signal::Kind::kRate:
        throw Error("error: input '" + name + "': the rate of a rate is not available");
      case Signal::Kind::kTable: return e.signal.table->rate(t);
    }
    return 0.0;
  }

  double evaluate(const Expr& e, double t) const {
    return e.evaluate([&](const std::string& n) {
      if (n == "t") return t;
      if (auto p = params_.find(n); p != params_.end()) return p->second;
      return value(n, t);
    });
  }

  // d/dt E(t, s1(t), ...) = ∂E/∂t + Σ ∂E/∂s_j · ṡ_j.
  double rate_of(const Expr& e, double t) const {
    double r = evaluate(e.derivative("t"), t);
    for (const std::string& n : e.symbols()) {
      if (signals_.count(n) != 0) r += evaluate(e.derivative(n), t) * rate(n, t);
    }
    return r;
  }

 private:
  struct Entry {
    Signal signal;
    std::optional<RoadProfile> road;
    double delay;
  };
  std::unordered_map<std::string, Entry> signals_;
  std::unordered_map<std::string, double> params_;
};

}  // namespace

std::optional<Dimension> quantity_dimension(const Model& model, std::string_view name) {
  if (const auto it = model.dimensions.find(std::string(name)); it != model.dimensions.end())
    return it->second;
  if (const auto k = model.graph.find_parameter(name); k && *k < model.parameter_dimensions.size())
    return model.parameter_dimensions[*k];
  if (name == "t") return Dimension::of(0, 0, 1);
  return variable_dimension(model.graph, model.bond_domains, name);
}

UnitOf quantity_units(const Model& model, const EquationSystem& system) {
  // An input is a source's value: the effort (Se) or flow (Sf) of its bond, when the bond's
  // domain is known; else the unit of the signal it reads, when that is a name.
  std::unordered_map<std::string, Dimension> inputs;
  for (const InputVariable& in : system.inputs()) {
    std::optional<Dimension> d;
    if (in.element != kInvalidId && in.element < model.graph.num_elements()) {
      const Element& el = model.graph.element(in.element);
      const auto bonds = model.graph.bonds_of(in.element);
      const bool effort = el.kind == ElementKind::kSe || el.kind == ElementKind::kMSe;
      const bool flow = el.kind == ElementKind::kSf || el.kind == ElementKind::kMSf;
      if (el.name == in.name && (effort || flow) && bonds.size() == 1 &&
          bonds[0] < model.bond_domains.size() && model.bond_domains[bonds[0]]) {
        const DomainInfo& info = domain_info(*model.bond_domains[bonds[0]]);
        d = effort ? info.effort : info.flow;
      }
    }
    if (!d) d = quantity_dimension(model, in.name);
    if (!d && in.signal.is_symbol()) d = quantity_dimension(model, in.signal.name());
    if (d) inputs.emplace(in.name, *d);
  }
  return [&model, inputs = std::move(inputs)](const std::string& name) {
    std::optional<Dimension> d;
    if (const auto it = inputs.find(name); it != inputs.end()) {
      d = it->second;
    } else {
      d = quantity_dimension(model, name);
    }
    return d ? d->to_string() : std::string();
  };
}

std::vector<double> initial_state(const Model& model, const EquationSystem& system) {
  std::vector<double> x0(system.states().size(), 0.0);
  // The states by name, indexed once: a model may give every state its initial value.
  std::unordered_map<std::string_view, std::size_t> state_at;
  if (!model.initial.empty()) {
    state_at.reserve(system.states().size());
    for (std::size_t i = 0; i < system.states().size(); ++i)
      state_at.emplace(system.states()[i].name, i);  // the first of a name, as a scan finds it
  }
  for (const auto& init : model.initial) {  // not a structured binding: clang 14 cannot capture one
    const std::string& name = init.first;
    const auto it = state_at.find(name);
    if (it == state_at.end()) {
      // The storage element (p_X, q_X) is where the model can be changed.
      SourceLocation where;
      if (name.size() > 2) {
        if (auto el = model.graph.find_element(name.substr(2)))
          where = model.graph.element(*el).location;
      }
      throw ModelError({{Severity::kError,
                         "init '" + name +
                             "': this element is in derivative causality, so it has no state of "
                             "its own; its value follows from the states it is tied to",
                         where,
                         {}}});
    }
    x0[it->second] = init.second;
  }
  return x0;
}

InputFunction signal_inputs(const Model& model, const EquationSystem& system) {
  auto bank = std::make_shared<const SignalBank>(model);
  std::vector<Expr> expressions;
  std::vector<Diagnostic> undefined;
  std::vector<std::string> declared;  // the inputs' names, for did-you-mean: at the first error
  for (const InputVariable& in : system.inputs()) {
    for (const std::string& name : in.signal.symbols()) {
      if (name == "t" || bank->has_param(name) || bank->has(name)) continue;
      std::string msg =
          "'" + in.name + "' reads the signal '" + name + "', which no 'input' statement defines";
      if (declared.empty()) {
        for (const Signal& sig : model.signals) declared.push_back(sig.name);
      }
      // The first 50 get a suggestion (each a scan of the inputs), so that thousands stay linear.
      std::optional<std::string> m;
      if (undefined.size() < 50) m = closest_match(name, declared);
      if (m) {
        msg += "; did you mean '" + *m + "'?";
      } else {
        msg += "; add 'input " + name + " = <expression of t>', or give it with --input " + name +
               "=EXPRESSION";
      }
      const SourceLocation where =
          in.element != kInvalidId ? model.graph.element(in.element).location : SourceLocation{};
      undefined.push_back({Severity::kError, std::move(msg), where, {}});
    }
    expressions.push_back(in.signal);
  }
  if (!undefined.empty()) throw ModelError(std::move(undefined));
  std::unordered_map<std::string_view, const Signal*> by_name;  // made at the first rate
  for (const Signal& sig : model.signals) {
    if (sig.kind == Signal::Kind::kRate) {
      if (by_name.empty()) {
        for (const Signal& other : model.signals) by_name.emplace(other.name, &other);
      }
      const auto it = by_name.find(sig.source);
      if (it != by_name.end() && it->second->kind == Signal::Kind::kRate) {
        throw Error("error: input '" + sig.name + "': the rate of a rate is not available");
      }
    }
  }
  return [expressions, bank](double t, std::span<double> u) {
    for (std::size_t j = 0; j < expressions.size(); ++j) u[j] = bank->evaluate(expressions[j], t);
  };
}

void check_table_spans(const Model& model, double t_start, double t_end) {
  std::unordered_map<std::string, double> params;
  for (const Parameter& p : model.graph.parameters()) params.emplace(p.name, p.value);
  std::vector<Diagnostic> errors = table_span_errors(model.signals, params, t_start, t_end);
  if (!errors.empty()) throw ModelError(std::move(errors));
}

namespace {

// Signals as constants plus sums of harmonics, or piecewise such (harmonic_inputs), by
// structure: nothing is sampled, so the result is exact wherever it is given.

// A signal by pieces: pieces[0] from −∞, pieces[i] from from[i − 1] on (increasing); each piece
// a plain HarmonicSignal (no `after`).
struct Piecewise {
  std::vector<double> from;
  std::vector<HarmonicSignal> pieces;

  static Piecewise plain(HarmonicSignal h) { return {{}, {std::move(h)}}; }
  [[nodiscard]] bool constant_pieces() const {
    return std::all_of(pieces.begin(), pieces.end(),
                       [](const HarmonicSignal& p) { return p.omega.empty(); });
  }
  // The piece in force at t.
  [[nodiscard]] std::size_t at(double t) const {
    return static_cast<std::size_t>(std::upper_bound(from.begin(), from.end(), t) - from.begin());
  }
};

// a ∘ b piece by piece, over the union of their switch times.
template <typename Op>
Piecewise combine(const Piecewise& a, const Piecewise& b, Op op) {
  std::vector<double> times;
  std::merge(a.from.begin(), a.from.end(), b.from.begin(), b.from.end(),
             std::back_inserter(times));
  times.erase(std::unique(times.begin(), times.end()), times.end());
  Piecewise out;
  out.from = times;
  out.pieces.push_back(op(a.pieces.front(), b.pieces.front()));
  for (const double t : times) out.pieces.push_back(op(a.pieces[a.at(t)], b.pieces[b.at(t)]));
  return out;
}

HarmonicSignal added(const HarmonicSignal& a, const HarmonicSignal& b) {
  HarmonicSignal s = a;
  s.constant += b.constant;
  s.omega.insert(s.omega.end(), b.omega.begin(), b.omega.end());
  s.phasor.insert(s.phasor.end(), b.phasor.begin(), b.phasor.end());
  return s;
}

HarmonicSignal scaled(HarmonicSignal h, double factor) {
  if (factor == 0.0) return {};  // switched off: no harmonics left to solve for
  h.constant *= factor;
  for (auto& p : h.phasor) p *= factor;
  return h;
}

class HarmonicReader {
 public:
  explicit HarmonicReader(const Model& model) {
    for (const Parameter& p : model.graph.parameters()) params_.emplace(p.name, p.value);
    for (const Signal& sig : model.signals) signals_.emplace(sig.name, &sig);
  }

  std::optional<Piecewise> of_expression(const Expr& e, int depth) {
    if (depth > kMaxDepth) return std::nullopt;
    if (only_parameters(e)) return Piecewise::plain({e.evaluate(params_), {}, {}, {}, {}});
    switch (e.kind()) {
      case Expr::Kind::kNumber: return Piecewise::plain({e.value(), {}, {}, {}, {}});
      case Expr::Kind::kSymbol: {
        const auto it = signals_.find(e.name());
        if (it == signals_.end()) return std::nullopt;  // t, or a name of the system's own
        return of_signal(*it->second, depth + 1);
      }
      case Expr::Kind::kAdd: {
        Piecewise total = Piecewise::plain({});
        for (const Expr& term : e.operands()) {
          auto h = of_expression(term, depth + 1);
          if (!h) return std::nullopt;
          total = combine(total, *h, added);
          if (total.pieces.size() > kMaxPieces) return std::nullopt;
        }
        return total;
      }
      case Expr::Kind::kMul: {
        // Constants times at most one harmonic factor; factors that are constant piece by piece
        // (steps) may multiply anything: a sine switched on or off.
        Piecewise product = Piecewise::plain({1.0, {}, {}, {}, {}});
        for (const Expr& f : e.operands()) {
          auto h = only_parameters(f) ? Piecewise::plain({f.evaluate(params_), {}, {}, {}, {}})
                                      : of_expression(f, depth + 1);
          if (!h) return std::nullopt;
          if (!product.constant_pieces() && !h->constant_pieces())
            return std::nullopt;  // a product of two harmonic signals is not harmonic
          const bool scale_h = product.constant_pieces();
          product = combine(product, *h, [scale_h](const HarmonicSignal& a, const HarmonicSignal& b) {
            return scale_h ? scaled(b, a.constant) : scaled(a, b.constant);
          });
          if (product.pieces.size() > kMaxPieces) return std::nullopt;
        }
        return product;
      }
      case Expr::Kind::kCall: {
        const bool step = e.function() == Function::kStep;
        if (!step && e.function() != Function::kSin && e.function() != Function::kCos)
          return std::nullopt;
        // sin, cos or step of a t + b, a and b constants.
        const Expr& arg = e.operands()[0];
        for (const std::string& s : arg.symbols()) {
          if (s != "t" && params_.count(s) == 0) return std::nullopt;
        }
        const Expr slope = arg.derivative("t");
        if (!only_parameters(slope)) return std::nullopt;
        const double a = slope.evaluate(params_);
        const double b = arg.evaluate([&](const std::string& s) {
          return s == "t" ? 0.0 : params_.at(s);
        });
        if (step) {
          // step(a t + b) = 1 from t = −b/a on, for a > 0; for a < 0 it is 1 up to and at −b/a,
          // which no right-continuous switch represents.
          const double at = -b / a;
          if (!(a > 0.0) || !std::isfinite(at)) return std::nullopt;
          return Piecewise{{at}, {HarmonicSignal{}, HarmonicSignal{1.0, {}, {}, {}, {}}}};
        }
        // cos(a t + b) = Re e^{ib} e^{iat}, sin(a t + b) = Re −i e^{ib} e^{iat}.
        std::complex<double> p = std::polar(1.0, b);
        if (e.function() == Function::kSin) p *= std::complex<double>(0.0, -1.0);
        return Piecewise::plain({0.0, {a}, {p}, {}, {}});
      }
      case Expr::Kind::kPow: return std::nullopt;
    }
    return std::nullopt;
  }

 private:
  static constexpr int kMaxDepth = 1000;
  // Switches of one input: each costs the exact run a jump (and, between output times, two
  // exponentials); a signal switching more often is left to the integrators.
  static constexpr std::size_t kMaxPieces = 1000;

  bool only_parameters(const Expr& e) const {
    for (const std::string& s : e.symbols()) {
      if (params_.count(s) == 0) return false;
    }
    return true;
  }

  // The signal a delay or a rate reads.
  std::optional<Piecewise> of_source(const Signal& sig, int depth) {
    const auto source = signals_.find(sig.source);
    if (source == signals_.end()) return std::nullopt;
    return of_signal(*source->second, depth + 1);
  }

  std::optional<Piecewise> of_signal(const Signal& sig, int depth) {
    if (depth > kMaxDepth) return std::nullopt;
    switch (sig.kind) {
      case Signal::Kind::kExpression: return of_expression(sig.expression, depth + 1);
      case Signal::Kind::kRoad: {
        // height(x) = Re Σ a_i e^{iφ_i} e^{i 2π n_i x} at x = v t.
        const RoadProfile road(sig.road);
        HarmonicSignal h;
        for (std::size_t i = 0; i < road.frequencies().size(); ++i) {
          h.omega.push_back(2.0 * M_PI * road.frequencies()[i] * sig.speed);
          h.phasor.push_back(std::polar(road.amplitudes()[i], road.phases()[i]));
        }
        return Piecewise::plain(std::move(h));
      }
      case Signal::Kind::kDelay: {
        auto h = of_source(sig, depth);
        if (!h) return std::nullopt;
        const double delay = sig.expression.evaluate(params_);
        for (double& t : h->from) t += delay;
        for (HarmonicSignal& piece : h->pieces) {
          for (std::size_t k = 0; k < piece.omega.size(); ++k)
            piece.phasor[k] *= std::polar(1.0, -piece.omega[k] * delay);
        }
        return h;
      }
      case Signal::Kind::kRate: {
        auto h = of_source(sig, depth);
        // A switch's rate holds a Dirac impulse: not a signal to sample.
        if (!h || h->pieces.size() != 1) return std::nullopt;
        HarmonicSignal& piece = h->pieces.front();
        piece.constant = 0.0;
        for (std::size_t k = 0; k < piece.omega.size(); ++k)
          piece.phasor[k] *= std::complex<double>(0.0, piece.omega[k]);
        return h;
      }
      case Signal::Kind::kTable: return std::nullopt;
    }
    return std::nullopt;
  }

  std::unordered_map<std::string, double> params_;
  std::unordered_map<std::string, const Signal*> signals_;
};

}  // namespace

std::optional<std::vector<HarmonicSignal>> harmonic_inputs(const Model& model,
                                                           const EquationSystem& system) {
  HarmonicReader reader(model);
  // The inputs whose rates reach ẋ (F) or the outputs (G): a switch there is an impulse.
  std::vector<bool> rate_read(system.inputs().size(), false);
  for (const auto* m : {&system.linear().F_sparse, &system.linear().G_sparse}) {
    for (Eigen::Index row = 0; row < m->outerSize(); ++row) {
      for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(*m, row); it; ++it) {
        if (it.value() != 0.0 && static_cast<std::size_t>(it.col()) < rate_read.size())
          rate_read[static_cast<std::size_t>(it.col())] = true;
      }
    }
  }
  std::vector<HarmonicSignal> out;
  for (std::size_t j = 0; j < system.inputs().size(); ++j) {
    auto h = reader.of_expression(system.inputs()[j].signal, 0);
    if (!h || (h->pieces.size() > 1 && rate_read[j])) return std::nullopt;
    HarmonicSignal signal = std::move(h->pieces.front());
    signal.switch_times = h->from;
    signal.after.assign(std::make_move_iterator(h->pieces.begin() + 1),
                        std::make_move_iterator(h->pieces.end()));
    out.push_back(std::move(signal));
  }
  return out;
}

RoadExcitation road_excitation(const Model& model, const EquationSystem& system,
                               const std::string& base) {
  RoadExcitation result;
  for (const Signal& sig : model.signals) {
    if (!base.empty()) {
      if (sig.name == base) result.road = &sig;
      continue;
    }
    if (sig.kind != Signal::Kind::kRoad) continue;
    if (result.road != nullptr) {
      throw Error("error: the model has two iso8608 roads, '" + result.road->name + "' and '" +
                  sig.name + "'; frequency-domain analysis needs the axles on one road");
    }
    result.road = &sig;
  }
  if (result.road == nullptr && !base.empty())
    throw Error("error: the model has no input '" + base + "'");
  if (result.road == nullptr)
    throw Error("error: the model has no iso8608 road input (input z = iso8608(...))");
  std::unordered_map<std::string, double> params;
  for (const Parameter& p : model.graph.parameters()) params.emplace(p.name, p.value);
  auto find = [&](const std::string& name) -> const Signal* {
    for (const Signal& sig : model.signals) {
      if (sig.name == name) return &sig;
    }
    return nullptr;
  };
  // Whether the input reaches the road through any chain of signals.
  std::function<bool(const std::string&, int)> reaches = [&](const std::string& name, int depth) {
    if (name == result.road->name) return true;
    const Signal* s = find(name);
    if (s == nullptr || depth > 64) return false;
    if (!s->source.empty() && reaches(s->source, depth + 1)) return true;
    for (const std::string& n : s->expression.symbols()) {
      if (reaches(n, depth + 1)) return true;
    }
    return false;
  };
  auto refuse_if_road = [&](const InputVariable& in, const std::string& path) {
    for (const std::string& n : in.signal.symbols()) {
      if (reaches(n, 0)) {
        throw Error("error: input '" + in.name + "' uses the road through an expression (" + path +
                    "); frequency-domain analysis takes only delays and rates of the road");
      }
    }
  };
  for (std::size_t k = 0; k < system.inputs().size(); ++k) {
    const InputVariable& in = system.inputs()[k];
    const Expr& e = in.signal;
    if (e.kind() != Expr::Kind::kSymbol || find(e.name()) == nullptr) {
      refuse_if_road(in, in.name + " = " + e.to_string());
      result.other_inputs.push_back(in.name);
      continue;
    }
    ExcitationChannel channel;
    channel.input = k;
    const Signal* sig = find(e.name());
    std::string path = in.name;
    for (int guard = 0; sig != nullptr && guard < 64; ++guard) {
      path += " <- " + sig->name;
      if (sig == result.road) break;
      if (sig->kind == Signal::Kind::kRate) {
        ++channel.derivative;
      } else if (sig->kind == Signal::Kind::kDelay) {
        channel.delay += sig->expression.evaluate(params);
      } else if (sig->expression.kind() == Expr::Kind::kSymbol &&
                 find(sig->expression.name()) != nullptr) {
        sig = find(sig->expression.name());
        continue;
      } else {
        sig = nullptr;
        break;
      }
      sig = find(sig->source);
    }
    if (sig == nullptr) {
      // Not the road: a constant load or a function of time. It shifts the mean, not the spectrum,
      // unless it uses the road: then the analysis cannot represent it.
      refuse_if_road(in, path);
      result.other_inputs.push_back(in.name);
      continue;
    }
    result.channels.push_back(channel);
  }
  return result;
}

std::vector<std::pair<std::string, std::string>> road_speed_overrides(const Model& model,
                                                                    double speed) {
  if (!(speed > 0.0) || !std::isfinite(speed))
    throw Error("a road speed must be positive and finite, got " + format_number(speed) + " m/s");
  std::vector<std::pair<std::string, std::string>> overrides;
  std::vector<Diagnostic> errors;
  char digits[32];
  const auto written = std::to_chars(digits, digits + sizeof digits, speed);  // round-trips
  const std::string value = std::string(digits, written.ptr) + " [m/s]";
  bool any = false;
  for (const Signal& s : model.signals) {
    if (s.kind != Signal::Kind::kRoad) continue;
    any = true;
    if (s.speed_parameter.empty()) {
      errors.push_back({Severity::kError,
                        "the road '" + s.name +
                            "' takes its speed from an expression that is not one parameter, so "
                            "setting the road speed cannot know which delays follow it; declare "
                            "the speed as a parameter (param v = 72 [km/h]), write speed = v and "
                            "the delays with v, or set that parameter itself",
                        s.location,
                        {}});
      continue;
    }
    const bool known = std::any_of(overrides.begin(), overrides.end(),
                                   [&](const auto& o) { return o.first == s.speed_parameter; });
    if (!known) overrides.emplace_back(s.speed_parameter, value);
  }
  if (!errors.empty()) throw ModelError(std::move(errors));
  if (!any) throw Error("the model has no iso8608 road whose speed could be set");
  return overrides;
}

}  // namespace bondgraph
