#include "plot.hpp"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <iostream>

#include "common.hpp"

namespace bgsim {

int run_program(const std::vector<std::string>& argv_strings) {
  std::vector<std::string> copy = argv_strings;
  std::vector<char*> argv;
  for (std::string& a : copy) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t child = 0;
  if (posix_spawnp(&child, argv[0], nullptr, nullptr, argv.data(), environ) != 0) return -1;
  int status = 0;
  if (waitpid(child, &status, 0) < 0) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128;
}

std::string gnuplot_quoted(const std::string& text) {
  std::string out = "'";
  for (char c : text) {
    out += c;
    if (c == '\'') out += '\'';
  }
  return out + "'";
}

std::string draw_with_gnuplot(const std::string& terminal, const std::string& body,
                              const std::filesystem::path& path) {
  const std::string pid = std::to_string(::getpid());
  const std::filesystem::path target = path.string() + ".tmp" + pid + path.extension().string();
  const std::filesystem::path script_path = path.string() + ".tmp" + pid + ".gp";
  const std::string script = "set terminal " + terminal + "\nset output " +
                             gnuplot_quoted(target.string()) + "\n" + body + "set output\n";
  if (!write_atomically(script_path, script)) return "cannot write '" + script_path.string() + "'";
  const int status = run_program({"gnuplot", script_path.string()});
  std::error_code ec;
  std::filesystem::remove(script_path, ec);
  if (status != 0) {
    std::filesystem::remove(target, ec);
    return status < 0 ? "cannot run gnuplot (tools/setup.sh installs gnuplot-nox)"
                      : "gnuplot failed drawing '" + path.string() + "'";
  }
  std::filesystem::rename(target, path, ec);
  if (ec) {
    std::filesystem::remove(target, ec);
    return "cannot write '" + path.string() + "'";
  }
  return "";
}

std::string plot(const Figure& figure, const std::filesystem::path& path) {
  const std::string ext = path.extension().string();
  std::string terminal;
  const int height =
      figure.panel_height * static_cast<int>(std::max<std::size_t>(1, figure.panels.size()));
  const std::string size = std::to_string(figure.width) + "," + std::to_string(height);
  if (ext == ".svg") {
    terminal = "svg size " + size + " dynamic noenhanced font 'sans,11' background rgb 'white'";
  } else if (ext == ".png") {
    terminal = "pngcairo size " + size + " noenhanced font 'sans,10'";
  } else if (ext == ".pdf") {
    terminal = "pdfcairo size " + std::to_string(figure.width / 100.0) + "in," +
               std::to_string(height / 100.0) + "in noenhanced font 'sans,9'";
  } else {
    return "unknown plot type '" + ext + "'; use .svg, .png or .pdf";
  }
  std::string s;
  s += "set grid\nset key top right opaque\nset mxtics\n";
  // The data travel inside the script as datablocks: one file, nothing to clean up but it.
  std::size_t block = 0;
  char buf[64];
  for (const Panel& p : figure.panels) {
    for (const Series& series : p.series) {
      s += "$d" + std::to_string(block++) + " << EOD\n";
      for (std::size_t i = 0; i < series.x.size() && i < series.y.size(); ++i) {
        std::snprintf(buf, sizeof buf, "%.9g %.9g\n", series.x[i], series.y[i]);
        s += buf;
      }
      s += "EOD\n";
    }
  }
  s += "set multiplot layout " + std::to_string(std::max<std::size_t>(1, figure.panels.size())) +
       ",1";
  if (!figure.title.empty()) s += " title " + gnuplot_quoted(figure.title) + " font 'sans,13'";
  s += "\n";
  block = 0;
  for (const Panel& p : figure.panels) {
    s += "set title " + gnuplot_quoted(p.title) + "\n";
    s += "set xlabel " + gnuplot_quoted(p.x_label) + "\nset ylabel " + gnuplot_quoted(p.y_label) + "\n";
    s += p.log_x ? "set logscale x\nset format x '%g'\n" : "unset logscale x\nset format x '% h'\n";
    s += p.log_y ? "set logscale y\nset format y '%.0e'\n"
                 : "unset logscale y\nset format y '% h'\n";
    s += "plot ";
    for (std::size_t k = 0; k < p.series.size(); ++k) {
      if (k != 0) s += ", ";
      s += "$d" + std::to_string(block++) + " using 1:2 with lines lw 1.5 title " +
           gnuplot_quoted(p.series[k].title);
    }
    if (p.series.empty()) s += "NaN notitle";
    s += "\n";
  }
  s += "unset multiplot\n";
  return draw_with_gnuplot(terminal, s, path);
}

int plot_or_report(const Figure& figure, const std::filesystem::path& path) {
  const std::string err = plot(figure, path);
  if (err.empty()) return 0;
  std::cerr << "bgsim: error: " << err << "\n";
  return 4;
}

}  // namespace bgsim
