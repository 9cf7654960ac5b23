// bgsim study: the paper's truck study (see docs/truck-study.md).

#include "common.hpp"

namespace bgsim {

int study_command(const std::vector<std::string>& args) {
  (void)args;
  throw UsageError{"study: not built yet"};
}

}  // namespace bgsim
