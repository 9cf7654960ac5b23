#pragma once
// The processes a sweep runs on. Two implementations, one linked into each executable:
// sweep_ranks_mpi.cpp (bgsim-mpi, built when CMake finds MPI) distributes the cases over the
// ranks of `mpirun`; sweep_ranks_local.cpp (bgsim, linked statically for its start-up time, and
// the tests) runs them in this process and refuses to run as one of several ranks, where every
// rank would run the whole sweep and write the same folder.

#include <functional>
#include <vector>

#include "bondgraph/sweep.hpp"

namespace bgsim {

/// Joins the ranks of the job this process was started in (MPI_Init under mpirun; nothing when
/// started alone), until the object is destroyed (MPI_Finalize). Throws bondgraph::Error when
/// started as one of several ranks by an executable built without MPI.
class SweepRanks {
 public:
  SweepRanks();
  ~SweepRanks();
  SweepRanks(const SweepRanks&) = delete;
  SweepRanks& operator=(const SweepRanks&) = delete;
  [[nodiscard]] int rank() const { return rank_; }
  [[nodiscard]] int size() const { return size_; }
  /// Runs the cases `cases` (indices into the plan, ascending) over the ranks, handed out in
  /// chunks as ranks ask for them (dynamic load balancing), one thread a rank; rank 0 works too,
  /// between answering requests. On rank 0 each row is given to `on_row` as it comes in (in no
  /// particular order), and `progress` counts them; the call returns true there and false on the
  /// others. With one rank: run_sweep with `threads`.
  bool run(const bondgraph::SweepPlan& plan, const bondgraph::SweepEvaluator& evaluator,
           unsigned threads, const std::vector<std::size_t>& cases,
           const std::function<void(bondgraph::SweepRow&&)>& on_row,
           const std::function<void(std::size_t, std::size_t)>& progress) const;
  /// Whether MPI is part of this executable.
  [[nodiscard]] static bool has_mpi();

 private:
  // The protocol over the ranks: defined by sweep_ranks_mpi.cpp only (alone, there are none).
  bool distribute(const bondgraph::SweepPlan& plan, const bondgraph::SweepEvaluator& evaluator,
                  const std::vector<std::size_t>& cases,
                  const std::function<void(bondgraph::SweepRow&&)>& on_row,
                  const std::function<void(std::size_t, std::size_t)>& progress) const;
  int rank_ = 0;
  int size_ = 1;
  bool initialised_ = false;
};

}  // namespace bgsim
