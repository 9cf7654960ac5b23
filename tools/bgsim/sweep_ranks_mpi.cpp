// SweepRanks with MPI: the cases handed out over the ranks of `mpirun`, rows gathered on rank 0.
//
// Protocol (one thread a rank calls MPI, so MPI_THREAD_FUNNELED is not even needed):
//   worker → 0, tag kRequest: the rows it finished since its last request (none at first),
//                             packed as bytes; it asks for more work by sending them;
//   0 → worker, tag kWork:    the 64-bit indices of the cases to run next (a resumed sweep runs
//                             only some); none means stop.
// Rank 0 evaluates cases too, one at a time, and answers every pending request between two, so
// a worker waits at most one case for its next chunk. Chunks shrink as the cases run out
// (a share of what remains), so the ranks finish together whatever the cases cost. A row is the
// same whichever rank computes it (the evaluator is a function of the case alone), so the
// table is the threaded run's, bit for bit.

// The C API only: the deprecated C++ bindings are not needed (and do not compile warning-free).
#define OMPI_SKIP_MPICXX 1
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "bondgraph/diagnostic.hpp"
#include "sweep_ranks.hpp"

namespace bgsim {

namespace {

constexpr int kRequest = 1;
constexpr int kWork = 2;

void check(int status, const char* call) {
  if (status != MPI_SUCCESS) {
    char text[MPI_MAX_ERROR_STRING];
    int length = 0;
    MPI_Error_string(status, text, &length);
    throw bondgraph::Error(std::string("error: ") + call + " failed: " + std::string(text, static_cast<std::size_t>(length)));
  }
}

template <class T>
void put(std::vector<char>& out, const T& value) {
  const auto* p = reinterpret_cast<const char*>(&value);
  out.insert(out.end(), p, p + sizeof(T));
}

template <class T>
T take(const std::vector<char>& in, std::size_t& at) {
  if (at + sizeof(T) > in.size()) throw bondgraph::Error("internal: a truncated row message");
  T value;
  std::memcpy(&value, in.data() + at, sizeof(T));
  at += sizeof(T);
  return value;
}

void pack(std::vector<char>& out, const bondgraph::SweepRow& row) {
  put<std::uint64_t>(out, row.index);
  put<std::uint8_t>(out, row.ok ? 1 : 0);
  put<std::uint64_t>(out, row.error.size());
  out.insert(out.end(), row.error.begin(), row.error.end());
  put<std::uint64_t>(out, row.values.size());
  for (const double v : row.values) put<double>(out, v);  // the bits, NaN included
}

// Unpacks rows and gives them to `on_row` (their points come from the plan, not the message).
std::size_t unpack(const std::vector<char>& in, const bondgraph::SweepPlan& plan,
                   const std::function<void(bondgraph::SweepRow&&)>& on_row) {
  std::size_t at = 0;
  std::size_t rows = 0;
  while (at < in.size()) {
    bondgraph::SweepRow row;
    row.index = take<std::uint64_t>(in, at);
    if (row.index >= plan.size()) throw bondgraph::Error("internal: a row out of range");
    row.ok = take<std::uint8_t>(in, at) != 0;
    const auto length = take<std::uint64_t>(in, at);
    if (at + length > in.size()) throw bondgraph::Error("internal: a truncated row message");
    row.error.assign(in.data() + at, length);
    at += length;
    const auto n = take<std::uint64_t>(in, at);
    row.values.resize(n);
    for (double& v : row.values) v = take<double>(in, at);
    row.point = plan.point(row.index);
    on_row(std::move(row));
    ++rows;
  }
  return rows;
}

}  // namespace

SweepRanks::SweepRanks() {
  // mpirun (OpenMPI) or a PMI launcher started us: join. Alone, stay out of MPI altogether (a
  // singleton MPI_Init costs time and may look for a daemon).
  const bool launched = std::getenv("OMPI_COMM_WORLD_SIZE") != nullptr ||
                        std::getenv("PMI_SIZE") != nullptr || std::getenv("PMIX_RANK") != nullptr;
  if (!launched) return;
  check(MPI_Init(nullptr, nullptr), "MPI_Init");
  initialised_ = true;
  check(MPI_Comm_rank(MPI_COMM_WORLD, &rank_), "MPI_Comm_rank");
  check(MPI_Comm_size(MPI_COMM_WORLD, &size_), "MPI_Comm_size");
}

SweepRanks::~SweepRanks() {
  if (initialised_) MPI_Finalize();
}

bool SweepRanks::has_mpi() {
  return true;
}

bool SweepRanks::run(const bondgraph::SweepPlan& plan, const bondgraph::SweepEvaluator& evaluator,
                     unsigned threads, const std::vector<std::size_t>& cases,
                     const std::function<void(bondgraph::SweepRow&&)>& on_row,
                     const std::function<void(std::size_t, std::size_t)>& progress) const {
  if (size_ == 1) {
    bondgraph::SweepRunOptions o;
    o.threads = threads;
    o.progress = progress;
    o.cases = cases;
    o.on_row = on_row;
    (void)bondgraph::run_sweep(plan, evaluator, o);
    return true;
  }
  try {
    return distribute(plan, evaluator, cases, on_row, progress);
  } catch (const std::exception& e) {
    // The other ranks wait for this one's messages: end the whole job, not this rank alone.
    std::fprintf(stderr, "bgsim-mpi: rank %d: %s\n", rank_, e.what());
    MPI_Abort(MPI_COMM_WORLD, 1);
    return false;
  }
}

bool SweepRanks::distribute(const bondgraph::SweepPlan& plan,
                            const bondgraph::SweepEvaluator& evaluator,
                            const std::vector<std::size_t>& cases,
                            const std::function<void(bondgraph::SweepRow&&)>& on_row,
                            const std::function<void(std::size_t, std::size_t)>& progress) const {
  const std::size_t total = cases.size();
  const auto ranks = static_cast<std::size_t>(size_);
  if (rank_ != 0) {
    std::vector<char> finished;
    std::vector<std::uint64_t> work;
    for (;;) {
      check(MPI_Send(finished.data(), static_cast<int>(finished.size()), MPI_BYTE, 0, kRequest,
                     MPI_COMM_WORLD),
            "MPI_Send");
      finished.clear();
      MPI_Status status;
      check(MPI_Probe(0, kWork, MPI_COMM_WORLD, &status), "MPI_Probe");
      int count = 0;
      check(MPI_Get_count(&status, MPI_UINT64_T, &count), "MPI_Get_count");
      work.resize(static_cast<std::size_t>(count));
      check(MPI_Recv(work.data(), count, MPI_UINT64_T, 0, kWork, MPI_COMM_WORLD, MPI_STATUS_IGNORE),
            "MPI_Recv");
      if (work.empty()) return false;
      for (const std::uint64_t i : work)
        pack(finished, bondgraph::evaluate_case(plan, evaluator, static_cast<std::size_t>(i)));
    }
  }
  std::size_t next = 0;  // the first of `cases` not handed out
  std::size_t done = 0;
  std::size_t working = ranks - 1;  // workers not yet told to stop
  auto chunk = [&]() {
    const std::size_t remaining = total - next;
    return std::clamp<std::size_t>(remaining / (8 * ranks), 1, 256);
  };
  auto report = [&](std::size_t rows) {
    for (std::size_t k = 0; k < rows; ++k) {
      ++done;
      if (progress) progress(done, total);
    }
  };
  std::vector<char> buffer;
  std::vector<std::uint64_t> work;
  auto answer = [&](const MPI_Status& status) {
    int bytes = 0;
    check(MPI_Get_count(&status, MPI_BYTE, &bytes), "MPI_Get_count");
    buffer.resize(static_cast<std::size_t>(bytes));
    check(MPI_Recv(buffer.data(), bytes, MPI_BYTE, status.MPI_SOURCE, kRequest, MPI_COMM_WORLD,
                   MPI_STATUS_IGNORE),
          "MPI_Recv");
    report(unpack(buffer, plan, on_row));
    work.clear();
    if (next < total) {
      const std::size_t end = next + chunk();
      for (; next < end; ++next) work.push_back(cases[next]);
    } else {
      --working;
    }
    check(MPI_Send(work.data(), static_cast<int>(work.size()), MPI_UINT64_T, status.MPI_SOURCE,
                   kWork, MPI_COMM_WORLD),
          "MPI_Send");
  };
  auto answer_pending = [&]() {
    for (;;) {
      int pending = 0;
      MPI_Status status;
      check(MPI_Iprobe(MPI_ANY_SOURCE, kRequest, MPI_COMM_WORLD, &pending, &status), "MPI_Iprobe");
      if (pending == 0) return;
      answer(status);
    }
  };
  while (next < total) {
    answer_pending();
    if (next >= total) break;
    const std::size_t begin = next;
    const std::size_t end = next + chunk();
    next = end;
    for (std::size_t k = begin; k < end; ++k) {
      on_row(bondgraph::evaluate_case(plan, evaluator, cases[k]));
      report(1);
      answer_pending();
    }
  }
  while (working > 0) {  // every case handed out: collect the last rows, stop the workers
    MPI_Status status;
    check(MPI_Probe(MPI_ANY_SOURCE, kRequest, MPI_COMM_WORLD, &status), "MPI_Probe");
    answer(status);
  }
  return true;
}

}  // namespace bgsim
