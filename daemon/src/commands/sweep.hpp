#pragma once
/// @file `qbeamd experiment --seeds`: the paper's Table 3 as a distribution over many seeds, run
/// on every core, in shards for a job-array engine, and merged from the shards' files.

#include <cstdint>
#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

#include "qbeam/core/sweep.hpp"

namespace qbeam::daemon {

struct SweepCommandOptions {
  std::string preset = "paper";
  std::vector<std::string> assignments;
  std::string seeds;               ///< "21-220", "1,4,9-12"
  int jobs = 0;                    ///< 0 = one per core
  std::string shard;               ///< "K/N": the K-th of N slices of the seeds, 1-based
  std::vector<std::string> merge;  ///< runs CSVs of shards to join instead of running
  std::string band = "goal";       ///< goal, tight, wide-tabular, ball
  std::string out_dir;
  bool json = false;
  bool progress = true;  ///< progress lines on stderr
};

/// "21-220" or "1,4,9-12" (ascending or not, no duplicates). Throws UsageError naming the part.
std::vector<std::int64_t> parse_seed_list(const std::string& spec);
/// "K/N" with 1 ≤ K ≤ N. Throws UsageError.
std::pair<int, int> parse_shard(const std::string& spec);
/// Every N-th seed from the K-th: slices that are disjoint and together all the seeds.
std::vector<std::int64_t> shard_seeds(const std::vector<std::int64_t>& seeds, int k, int n);

/// The runs as CSV with a first line that names the experiment (merging checks it).
std::string runs_to_csv(const std::vector<SweepRun>& runs, const std::string& experiment_line);
/// Reads runs_to_csv()'s text back; `experiment_line` gets its first line. Throws UsageError
/// naming the file and line.
std::vector<SweepRun> runs_from_csv(const std::string& text, const std::string& name,
                                    std::string& experiment_line);

void print_sweep_table(const SweepSummary& summary, const ExperimentConfig& config,
                       const std::string& title, std::ostream& out);

int run_sweep_command(const SweepCommandOptions& options, std::ostream& out, std::ostream& err);

}  // namespace qbeam::daemon
