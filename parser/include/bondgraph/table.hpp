#pragma once
/// @file
/// A signal given by a table of (time, value) rows, as read from CSV by `input u = table(...)`.
/// See docs/language.md.

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace bondgraph {

/// y(t) from rows (t_i, y_i) with strictly increasing times, at least two of them.
///
/// Evaluation finds the row interval of t by starting from the interval of the previous call
/// (the solver asks mostly for increasing times): amortised O(1) when t moves forward by a few
/// rows at a time, O(log n) otherwise. It is safe to call from several threads at once.
class TimeTable {
 public:
  enum class Interpolation : std::uint8_t {
    kLinear,  ///< straight lines between the rows
    kHold,    ///< zero-order hold: y_i on [t_i, t_{i+1})
  };
  /// What the table gives outside [t_first, t_last].
  enum class Extrapolation : std::uint8_t {
    kError,   ///< nothing: the model checks the simulated span before it starts (the default);
              ///< a solver that probes past the end gets the end value
    kHold,    ///< the first value before the table, the last after it
    kLinear,  ///< the first and last intervals' lines continued (linear interpolation only)
  };

  /// Throws Error unless there are at least two rows, as many values as times, finite numbers
  /// and strictly increasing times.
  TimeTable(std::vector<double> times, std::vector<double> values,
            Interpolation interpolation = Interpolation::kLinear,
            Extrapolation extrapolation = Extrapolation::kError);
  TimeTable(const TimeTable&) = delete;
  TimeTable& operator=(const TimeTable&) = delete;

  [[nodiscard]] double value(double t) const;
  /// dy/dt: the slope of the interval that holds t (the later one at a row's time, the last
  /// one at the last row); 0 outside the table (and from the last row on when held) unless it
  /// extrapolates linearly; 0 everywhere for a hold table, whose jumps have no derivative (the
  /// model language refuses `rate` of one).
  [[nodiscard]] double rate(double t) const;

  [[nodiscard]] double t_first() const { return times_.front(); }
  [[nodiscard]] double t_last() const { return times_.back(); }
  [[nodiscard]] std::size_t size() const { return times_.size(); }
  [[nodiscard]] Interpolation interpolation() const { return interpolation_; }
  [[nodiscard]] Extrapolation extrapolation() const { return extrapolation_; }

 private:
  /// The interval [t_i, t_{i+1}) that holds t, clamped to 0 .. n−2.
  [[nodiscard]] std::size_t interval(double t) const;

  std::vector<double> times_, values_;
  Interpolation interpolation_;
  Extrapolation extrapolation_;
  mutable std::atomic<std::size_t> last_{0};  // the interval of the previous call, a hint only
};

}  // namespace bondgraph
