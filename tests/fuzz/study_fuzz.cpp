// libFuzzer target: bytes as a study file (bgsim study) through load_study, which reads, checks
// and resolves the configuration; the study itself is not run. load_study takes a path and no
// text, so each input is written to a file in a folder of this process's own, beside copies of
// the shipped truck specs that a study names ("spec": "paper.json").
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

#include "bondgraph/diagnostic.hpp"
#include "fuzz_support.hpp"
#include "study.hpp"

namespace {

namespace fs = std::filesystem;

fs::path folder;  // this process's scratch folder, removed at exit

void remove_folder() {
  std::error_code ignored;
  fs::remove_all(folder, ignored);
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  std::string pattern = (fs::temp_directory_path() / "bgsim-study-fuzz-XXXXXX").string();
  if (mkdtemp(pattern.data()) == nullptr) bondgraph::fuzz::bug("cannot make a scratch folder");
  folder = pattern;
  std::atexit(remove_folder);
  for (const char* spec : {"paper.json", "full.json"})
    fs::copy_file(fs::path(BONDGRAPH_TRUCK_MODELS) / spec, folder / spec);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const fs::path file = folder / "study.json";
  {
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
    if (!out) bondgraph::fuzz::bug("cannot write the study file");
  }
  try {
    (void)bgsim::load_study(file);
  } catch (const bondgraph::Error& e) {
    bondgraph::fuzz::refused(e.what());  // naming the file and the key: fine
  }
  return 0;
}
