#include "plot.hpp"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <iostream>
#include <optional>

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

std::string draw_with_gnuplot(const std::vector<Drawing>& drawings) {
  if (drawings.empty()) return "";
  const std::string pid = std::to_string(::getpid());
  std::vector<std::filesystem::path> targets;
  std::string script;
  for (const Drawing& d : drawings) {
    targets.push_back(d.path.string() + ".tmp" + pid + d.path.extension().string());
    // `reset` between drawings: each starts from gnuplot's defaults, as in a process of its own.
    script += "set terminal " + d.terminal + "\nset output " +
              gnuplot_quoted(targets.back().string()) + "\n" + d.body + "set output\nreset\n";
  }
  const std::filesystem::path& first = drawings.front().path;
  const std::filesystem::path script_path = first.string() + ".tmp" + pid + ".gp";
  if (!write_atomically(script_path, script))  // the script goes beside the first target
    return "cannot write '" + first.string() + "': its folder does not exist or is not writable";
  const int status = run_program({"gnuplot", script_path.string()});
  std::error_code ec;
  std::filesystem::remove(script_path, ec);
  auto remove_targets = [&]() {
    for (const auto& t : targets) std::filesystem::remove(t, ec);
  };
  if (status != 0) {
    remove_targets();
    if (status < 0) return "cannot run gnuplot (tools/setup.sh installs gnuplot-nox)";
    std::string names;
    for (const Drawing& d : drawings) names += (names.empty() ? "'" : ", '") + d.path.string() + "'";
    return "gnuplot failed drawing " + names;
  }
  for (std::size_t i = 0; i < drawings.size(); ++i) {
    std::filesystem::rename(targets[i], drawings[i].path, ec);
    if (ec) {
      remove_targets();
      return "cannot write '" + drawings[i].path.string() + "'";
    }
  }
  return "";
}

std::string draw_with_gnuplot(const std::string& terminal, const std::string& body,
                              const std::filesystem::path& path) {
  return draw_with_gnuplot(std::vector<Drawing>{{terminal, body, path}});
}

std::optional<Drawing> figure_drawing(const Figure& figure, const std::filesystem::path& path) {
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
    return std::nullopt;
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
  return Drawing{terminal, s, path};
}

std::string unknown_plot_type(const std::filesystem::path& path) {
  return "unknown plot type '" + path.extension().string() + "'; use .svg, .png or .pdf";
}

std::string plot(const Figure& figure, const std::filesystem::path& path) {
  std::optional<Drawing> d = figure_drawing(figure, path);
  if (!d) return unknown_plot_type(path);
  return draw_with_gnuplot(std::vector<Drawing>{std::move(*d)});
}

std::string PlotBatch::add(const Figure& figure, const std::filesystem::path& path) {
  std::optional<Drawing> d = figure_drawing(figure, path);
  if (!d) return unknown_plot_type(path);
  drawings_.push_back(std::move(*d));
  return "";
}

std::string PlotBatch::draw() {
  std::string err = draw_with_gnuplot(drawings_);
  drawings_.clear();
  return err;
}

int plot_or_report(const Figure& figure, const std::filesystem::path& path) {
  const std::string err = plot(figure, path);
  if (err.empty()) return 0;
  std::cerr << "bgsim: error: " << err << "\n";
  return 4;
}

}  // namespace bgsim
