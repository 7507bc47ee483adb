// eadreg: register a pair, evaluate a data set, or export training data.
// Exit codes: 0 success, 1 runtime failure (bad file, failed registration in
// `register`), 2 bad command line.
#include <algorithm>
#include <chrono>
#include <csignal>
#include <limits>
#include <memory>
#include <cstdio>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include <eadreg/core/metrics.hpp>
#include <eadreg/eadreg.hpp>

#include "args.hpp"
#include "common.hpp"
#include "dump.hpp"
#include "json.hpp"
#include "odometry.hpp"
#include "output_file.hpp"
#include "progress.hpp"
#include "turn.hpp"
#include "view.hpp"

namespace {

using eadreg::cli::Args;
using eadreg::cli::finish_stdout;
using eadreg::cli::usage_error;

const char* kRegisterUsage =
    "  eadreg register SRC TGT [--weights F] [--threads N] [--json] [pipeline options]\n"
    "              (--json prints one JSON object on standard output; exit 0 only when the status is ok)\n";
const char* kEvalUsage =
    "  eadreg eval (--kitti ROOT --seq SS [--interval 10] | --pairs FILE --scans DIR)\n"
    "              [--weights F] [--threads N] [--limit N (0: all pairs)] [--json OUT] [pipeline options]\n"
    "              [--success-rte M (2)] [--success-rre DEG (5): a pair succeeds below both]\n"
    "              [--turn-yaw DEG [--turn-tilt DEG] [--turn-seed S (0)]: each source turned about its sensor\n"
    "               by a random yaw in +-DEG (roll and pitch in +-DEG), its ground truth with it]\n"
    "              (a pair whose scans cannot be read is reported and skipped; exit 1 at the end if any was)\n";
const char* kDumpUsage =
    "  eadreg dump (--kitti ROOT --seq SS [--interval 10] | --pairs FILE --scans DIR) --out DIR\n"
    "              [--levels 256,512,1024] [--copies N] [--augment-yaw DEG] [--augment-tilt DEG] [--seed S]\n"
    "              [--radius R] [--bgmm-distance mean|bhattacharyya] [--no-ground-mask] [--ground-band M]\n"
    "              [--weights F [--detector-sigma-power P] | --dense [--candidates M] [--local-k k] [--context-k k]]\n";
const char* kViewUsage =
    "  eadreg view SRC TGT --out FILE.png|svg [--T F] [--gt F] [--weights F] [--correspondences N]\n"
    "              [--correct-within M] [pipeline options]   (T files: 12 or 16 numbers, row-major)\n";
const char* kOdometryUsage =
    "  eadreg odometry (--kitti ROOT --seq SS | --scans DIR) --out POSES.txt [--prior none|constant-velocity]\n"
    "              [--first N] [--last M (default: the last scan file)] [--skip K] [--replace FRAME:SCAN] [--max-gap N] [--deskew] [--json OUT]\n"
    "              [--weights F] [pipeline options]   (docs/odometry.md)\n";
const char* kPipelineUsageHead =
    "pipeline options: --preset kitti|paper|odometry (odometry: its default), then any PipelineOptions member\n"
    "as --MEMBER.PATH VALUE (booleans: true|false) or by its alias in parentheses; counts of 0 mean the model's:\n";
const char* kPipelineUsageTail =
    "scans: KITTI .bin, .ply or .pcd (NaN points of a PCD are dropped and counted);\n"
    "       --vertical-angle-correction DEG raises every point by DEG degrees of elevation\n"
    "       (KITTI's recorded HDL-64E scans only: 0.205; docs/odometry.md)\n"
    "model: --weights F, else $EADREG_MODEL, else the installed or source-tree models/eadreg.eadw\n";

std::string pipeline_usage() { return kPipelineUsageHead + eadreg::cli::option_flags_help() + kPipelineUsageTail; }

std::string usage() {
  return std::string("usage:\n") + kRegisterUsage + kEvalUsage + kDumpUsage + kViewUsage + kOdometryUsage + pipeline_usage();
}

/// `eadreg CMD --help`: the command's usage on stdout, exit 0.
int print_usage(const char* command_usage, bool pipeline) {
  std::printf("usage:\n%s%s", command_usage, pipeline ? pipeline_usage().c_str() : "");
  return 0;
}

using eadreg::cli::kScanPolicy;

std::set<std::string> with(std::set<std::string> a, const std::set<std::string>& b) {
  a.insert(b.begin(), b.end());
  return a;
}

void print_transform(const eadreg::Transform& T) {
  for (int r = 0; r < 4; ++r) std::printf("  % .9f % .9f % .9f % .9f\n", T(r, 0), T(r, 1), T(r, 2), T(r, 3));
}

void write_result_json(eadreg::cli::JsonWriter& j, const eadreg::RegistrationResult& r, std::size_t source_dropped,
                       std::size_t target_dropped) {
  j.begin_object();
  j.field("status", eadreg::to_string(r.status)).field("message", r.message);
  j.field("source_dropped_non_finite", source_dropped).field("target_dropped_non_finite", target_dropped);
  j.key("T_target_source").begin_array();
  for (int i = 0; i < 4; ++i)
    for (int c = 0; c < 4; ++c) j.value(r.T_target_source(i, c));
  j.end_array();
  j.field("coarse_confidence", r.coarse_confidence).field("fine_confidence", r.fine_confidence);
  j.field("inlier_ratio", r.inlier_ratio).field("structure_ratio", r.structure_ratio);
  j.field("symmetry_margin", r.symmetry_margin).field("collapse_ratio", r.collapse_ratio).field("mirror_gain", r.mirror_gain);
  j.field("dense_iterations", r.dense_iterations).field("dense_converged", r.dense_converged);
  j.field("scale", r.scale);
  j.field("coarse_k", r.coarse_k).field("coarse_hypothesis", r.coarse_hypothesis).field("total_ms", r.total_ms);
  j.key("stage_ms").begin_object();
  for (const auto& s : r.stage_times) j.field(s.stage, s.ms);
  j.end_object().end_object();
}

/// "N non-finite points dropped" lines for scans that had any (PCD padding).
void report_dropped(const std::string& path, const eadreg::io::Scan& scan) {
  if (scan.dropped_non_finite > 0) {
    std::fprintf(stderr, "eadreg: %s: %zu points with NaN/Inf coordinates dropped (%lld kept)\n", path.c_str(),
                 scan.dropped_non_finite, static_cast<long long>(scan.xyz.cols()));
  }
}

int cmd_register(const std::vector<std::string>& argv) {
  const Args args(argv, eadreg::cli::pipeline_valued_options(), with(eadreg::cli::pipeline_flags(), {"json"}));
  if (args.positional().size() != 2) {
    throw usage_error("register needs exactly two scans, SRC and TGT; " + args.describe_positional());
  }
  // Every option is checked before a scan is read.
  const eadreg::PipelineOptions options = eadreg::cli::pipeline_options(args);
  // FPFH or the learned backbone, as the model says.
  const eadreg::ModelPipeline pipeline(eadreg::cli::load_model(eadreg::cli::resolve_model_path(args)), options);
  eadreg::cli::check_pipeline_options(pipeline);
  const auto source = eadreg::cli::read_scan(args.positional()[0], args);
  const auto target = eadreg::cli::read_scan(args.positional()[1], args);
  report_dropped(args.positional()[0], source);
  report_dropped(args.positional()[1], target);
  const eadreg::RegistrationResult r = pipeline.register_pair(source.xyz, target.xyz);
  if (args.flag("json")) {
    eadreg::cli::JsonWriter j;
    write_result_json(j, r, source.dropped_non_finite, target.dropped_non_finite);
    std::printf("%s\n", j.str().c_str());
  } else {
    std::printf("status: %s%s%s\n", eadreg::to_string(r.status), r.message.empty() ? "" : " - ", r.message.c_str());
    std::printf("T_target_source:\n");
    print_transform(r.T_target_source);
    std::printf("confidence: coarse %.3f, fine %.3f; inlier ratio %.3f, off the ground %.3f (coarse K %d, answer %d)\n",
                r.coarse_confidence, r.fine_confidence, r.inlier_ratio, r.structure_ratio, r.coarse_k, r.coarse_hypothesis);
    if (source.dropped_non_finite + target.dropped_non_finite > 0) {
      std::printf("dropped non-finite points: source %zu, target %zu\n", source.dropped_non_finite,
                  target.dropped_non_finite);
    }
    std::printf("time: %.1f ms (", r.total_ms);
    for (std::size_t i = 0; i < r.stage_times.size(); ++i)
      std::printf("%s%s %.1f", i ? ", " : "", r.stage_times[i].stage.c_str(), r.stage_times[i].ms);
    std::printf(")\n");
  }
  finish_stdout();
  return r.ok() ? 0 : 1;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/// One pair of `eval`: its result, or the error that stopped it.
struct EvalOutcome {
  eadreg::RegistrationResult result;
  eadreg::PairMetrics metrics;
  std::size_t dropped_non_finite = 0;
  std::string error;  ///< non-empty: the pair could not be registered
};

int cmd_eval(const std::vector<std::string>& argv) {
  const Args args(argv, with(eadreg::cli::pipeline_valued_options(), {"kitti", "seq", "interval", "pairs", "scans", "json", "limit", "success-rte", "success-rre", "turn-yaw", "turn-tilt", "turn-seed"}),
                  eadreg::cli::pipeline_flags());
  if (!args.positional().empty()) throw usage_error("eval takes no positional argument, found '" + args.positional()[0] + "'");
  // Options first, then the output, then the model and the pair list.
  const auto limit = static_cast<std::size_t>(args.integer("limit", 0, 0, 1 << 30));
  eadreg::SuccessThresholds success;
  success.max_rte_m = args.real("success-rte", success.max_rte_m, 1e-6, 1e6);
  success.max_rre_deg = args.real("success-rre", success.max_rre_deg, 1e-6, 180.0);
  const eadreg::PipelineOptions options = eadreg::cli::pipeline_options(args);
  std::unique_ptr<eadreg::cli::OutputFile> json_out;
  if (args.has("json")) json_out = std::make_unique<eadreg::cli::OutputFile>(args.get("json", ""));
  const eadreg::ModelPipeline pipeline(eadreg::cli::load_model(eadreg::cli::resolve_model_path(args)), options);
  eadreg::cli::check_pipeline_options(pipeline);
  std::vector<eadreg::cli::PairJob> jobs = eadreg::cli::pair_jobs(args);
  if (limit > 0 && jobs.size() > limit) jobs.resize(limit);
  const std::vector<eadreg::Transform> source_turns = eadreg::cli::SourceTurns(args).turn_all(jobs);

  std::vector<EvalOutcome> outcomes;
  std::vector<eadreg::PairMetrics> metrics;  // of the registered pairs
  std::map<std::string, std::vector<double>> stage_ms;
  eadreg::cli::Progress progress(jobs.size());
  for (std::size_t i = 0; i < jobs.size(); ++i) {
    const eadreg::cli::PairJob& job = jobs[i];
    EvalOutcome o;
    // A pair that cannot be read or registered is recorded, not fatal.
    try {
      if (!job.error.empty()) throw eadreg::io_error(job.error);
      auto source = eadreg::cli::read_scan(job.source_path, args);
      eadreg::cli::SourceTurns::turn_points(source_turns[i], source.xyz);
      const auto target = eadreg::cli::read_scan(job.target_path, args);
      o.dropped_non_finite = source.dropped_non_finite + target.dropped_non_finite;
      o.result = pipeline.register_pair(source.xyz, target.xyz);
      o.metrics = eadreg::evaluate_pair(o.result.T_target_source, job.T_target_source, std::numeric_limits<double>::quiet_NaN(), success);
      o.metrics.time_ms = o.result.total_ms;
      for (const auto& st : o.result.stage_times) stage_ms[st.stage].push_back(st.ms);
      metrics.push_back(o.metrics);
    } catch (const eadreg::error& e) {
      o.error = e.what();
      std::fprintf(stderr, "eadreg: pair %zu -> %zu: %s\n", job.source, job.target, e.what());
    }
    outcomes.push_back(std::move(o));
    progress.advance();
  }
  progress.finish();
  const std::size_t errors = jobs.size() - metrics.size();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  eadreg::MetricsSummary s;
  if (!metrics.empty()) {
    s = eadreg::summarize(metrics);
  } else {
    s.rte_mean_m = s.rte_std_m = s.rre_mean_deg = s.rre_std_deg = s.time_median_ms = s.time_mean_ms = nan;
  }
  // Recall over every pair: one that could not be read is a failure.
  s.pairs = jobs.size();
  s.recall = static_cast<double>(s.successes) / static_cast<double>(jobs.size());
  std::printf("%-10s | %-16s | %-16s | %-7s | %s\n", "pairs", "RTE (m)", "RRE (deg)", "Recall", "Time (ms, median)");
  std::printf("%-10zu | %.3f +- %.3f   | %.3f +- %.3f   | %5.1f%% | %.1f\n", jobs.size(), s.rte_mean_m, s.rte_std_m,
              s.rre_mean_deg, s.rre_std_deg, 100.0 * s.recall, s.time_median_ms);
  std::printf("stage medians (ms):");
  for (const auto& [name, v] : stage_ms) std::printf(" %s %.1f", name.c_str(), median(v));
  std::printf("\n");
  if (errors > 0) {
    std::printf("errors: %zu of %zu pairs could not be registered (counted as failures):\n", errors, jobs.size());
    for (std::size_t i = 0; i < jobs.size(); ++i) {
      if (!outcomes[i].error.empty()) {
        std::printf("  %zu -> %zu: %s\n", jobs[i].source, jobs[i].target, outcomes[i].error.c_str());
      }
    }
  }
  if (json_out) {
    eadreg::cli::JsonWriter j;
    j.begin_object();
    j.field("pairs", jobs.size()).field("succeeded", s.successes).field("recall", s.recall);
    j.field("errors", errors);
    j.field("rte_mean_m", s.rte_mean_m).field("rte_std_m", s.rte_std_m);
    j.field("rre_mean_deg", s.rre_mean_deg).field("rre_std_deg", s.rre_std_deg);
    j.field("time_median_ms", s.time_median_ms).field("time_mean_ms", s.time_mean_ms);
    j.key("stage_median_ms").begin_object();
    for (const auto& [name, v] : stage_ms) j.field(name, median(v));
    j.end_object();
    j.key("per_pair").begin_array();
    for (std::size_t i = 0; i < jobs.size(); ++i) {
      const EvalOutcome& o = outcomes[i];
      j.begin_object().field("src", jobs[i].source).field("dst", jobs[i].target);
      if (!o.error.empty()) {
        j.field("status", "error").field("error", o.error).field("success", false).end_object();
        continue;
      }
      j.field("rte_m", o.metrics.rte_m).field("rre_deg", o.metrics.rre_deg).field("ms", o.metrics.time_ms);
      j.field("status", eadreg::to_string(o.result.status)).field("coarse_k", o.result.coarse_k);
      j.field("coarse_hypothesis", o.result.coarse_hypothesis);
      const eadreg::PairMetrics coarse = eadreg::evaluate_pair(o.result.T_coarse, jobs[i].T_target_source);
      j.field("coarse_rte_m", coarse.rte_m).field("coarse_rre_deg", coarse.rre_deg);
      j.field("fine_confidence", o.result.fine_confidence);
      j.field("inlier_ratio", o.result.inlier_ratio).field("structure_ratio", o.result.structure_ratio);
      j.field("target_structure_share", o.result.target_structure_share);
      j.field("weak_direction_support", o.result.weak_direction_support);
      j.field("symmetry_margin", o.result.symmetry_margin).field("collapse_ratio", o.result.collapse_ratio);
      j.field("mirror_gain", o.result.mirror_gain);
      j.field("dense_iterations", o.result.dense_iterations).field("dense_converged", o.result.dense_converged);
      j.field("scale", o.result.scale);
      j.field("dropped_non_finite", o.dropped_non_finite);
      j.field("success", o.metrics.success).end_object();
    }
    j.end_array().end_object();
    json_out->write_and_close(j.str() + "\n");
  }
  finish_stdout();
  return errors == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  // A file-size limit then fails the write (EFBIG, reported) instead of
  // killing the process with a truncated output.
  std::signal(SIGXFSZ, SIG_IGN);
  eadreg::cli::hold_closed_standard_streams();
  eadreg::retain_freed_memory();
  std::vector<std::string> rest(argv + std::min(argc, 2), argv + argc);
  const std::string command = argc > 1 ? argv[1] : "";
  const bool help = std::find_if(rest.begin(), rest.end(), [](const std::string& a) { return a == "--help" || a == "-h"; }) != rest.end();
  try {
    if (command == "register") return help ? print_usage(kRegisterUsage, true) : cmd_register(rest);
    if (command == "eval") return help ? print_usage(kEvalUsage, true) : cmd_eval(rest);
    if (command == "dump") return help ? print_usage(kDumpUsage, false) : eadreg::cli::cmd_dump(rest);
    if (command == "view") return help ? print_usage(kViewUsage, true) : eadreg::cli::cmd_view(rest);
    if (command == "odometry") return help ? print_usage(kOdometryUsage, true) : eadreg::cli::cmd_odometry(rest);
    if (command == "-h" || command == "--help" || command == "help") {
      std::printf("%s", usage().c_str());
      finish_stdout();
      return 0;
    }
    throw usage_error(command.empty() ? "no command given" : "unknown command '" + command + "'");
  } catch (const usage_error& e) {
    std::fprintf(stderr, "eadreg: %s\n%s", e.what(), usage().c_str());
    return 2;
  } catch (const eadreg::error& e) {
    std::fprintf(stderr, "eadreg: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "eadreg: unexpected error: %s\n", e.what());
    return 1;
  }
}
