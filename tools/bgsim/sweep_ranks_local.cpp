// SweepRanks without MPI: one process, the cases on its threads.

#include <cstdlib>
#include <string>

#include "bondgraph/diagnostic.hpp"
#include "sweep_ranks.hpp"

namespace bgsim {

SweepRanks::SweepRanks() {
  // The launchers' own variables: OpenMPI's mpirun, and PMI (MPICH, Slurm's srun).
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE"}) {
    const char* value = std::getenv(name);
    if (value != nullptr && std::atoi(value) > 1) {
      throw bondgraph::Error(
          "error: this bgsim was built without MPI, but it runs as one of " + std::string(value) +
          " ranks (" + name +
          "): each would run the whole sweep and write the same folder; run bgsim-mpi under "
          "mpirun (built when CMake finds MPI: Debian libopenmpi-dev), or bgsim alone");
    }
  }
}

SweepRanks::~SweepRanks() = default;

bool SweepRanks::has_mpi() {
  return false;
}

bool SweepRanks::run(const bondgraph::SweepPlan& plan, const bondgraph::SweepEvaluator& evaluator,
                     unsigned threads, const std::vector<std::size_t>& cases,
                     const std::function<void(bondgraph::SweepRow&&)>& on_row,
                     const std::function<void(std::size_t, std::size_t)>& progress) const {
  bondgraph::SweepRunOptions o;
  o.threads = threads;
  o.progress = progress;
  o.cases = cases;
  o.on_row = on_row;
  (void)bondgraph::run_sweep(plan, evaluator, o);
  return true;
}

}  // namespace bgsim
