#pragma once
// Plots drawn by gnuplot: a figure of stacked panels, each with one or more line series.

#include <filesystem>
#include <string>
#include <vector>

namespace bgsim {

struct Series {
  std::string title;
  std::vector<double> x, y;
};

struct Panel {
  std::string title;
  std::string x_label, y_label;  ///< with units: "frequency [Hz]"
  bool log_x = false;
  bool log_y = false;
  std::vector<Series> series;
};

struct Figure {
  std::string title;
  std::vector<Panel> panels;  ///< stacked top to bottom
  int width = 900;            ///< [px]
  int panel_height = 320;     ///< [px] per panel
};

/// One gnuplot drawing: the commands `body` on terminal `terminal` ("svg size 800,600 ..."),
/// into `path`.
struct Drawing {
  std::string terminal;
  std::string body;
  std::filesystem::path path;
};

/// Draws `figure` into `path` (.svg, .png or .pdf) with gnuplot, atomically: gnuplot writes a
/// temporary file that is renamed into place only when it succeeded. Returns an error message, or
/// an empty string on success.
[[nodiscard]] std::string plot(const Figure& figure, const std::filesystem::path& path);

/// Figures drawn by one gnuplot process (a start-up of about 20 ms of CPU instead of one a
/// figure), each written atomically as plot() writes it. add() queues a figure (an error message
/// for an unknown file type, else ""); draw() draws them all and returns an error message naming
/// them, or "" on success; when gnuplot fails, none of them is written.
class PlotBatch {
 public:
  [[nodiscard]] std::string add(const Figure& figure, const std::filesystem::path& path);
  [[nodiscard]] std::string draw();

 private:
  std::vector<Drawing> drawings_;
};

/// plot(), with a failure printed as "bgsim: error: ..." on stderr: 0, or the exit code 4.
int plot_or_report(const Figure& figure, const std::filesystem::path& path);

/// Runs the drawings in one gnuplot process, each output going to a temporary beside its path,
/// all renamed into place only when gnuplot succeeded; the script is a temporary file too.
/// Returns an error message, or an empty string on success.
[[nodiscard]] std::string draw_with_gnuplot(const std::vector<Drawing>& drawings);

/// Runs the gnuplot commands `body` on terminal `terminal` ("svg size 800,600 ...") with the output
/// going to a temporary beside `path`, renamed into place only when gnuplot succeeded; the script
/// is a temporary file too. Returns an error message, or an empty string on success.
[[nodiscard]] std::string draw_with_gnuplot(const std::string& terminal, const std::string& body,
                                            const std::filesystem::path& path);

/// `text` in gnuplot's string syntax: single quotes, a quote written twice.
std::string gnuplot_quoted(const std::string& text);

/// Runs a program found on PATH with these arguments and waits; its exit status, or -1 when it
/// could not be started.
int run_program(const std::vector<std::string>& argv);

}  // namespace bgsim
