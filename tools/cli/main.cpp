// eadreg: register a pair, evaluate a data set, or export training data.
// Exit codes: 0 success, 1 runtime failure (bad file, failed registration in
// `register`), 2 bad command line.
#include <algorithm>
#include <chrono>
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
#include "progress.hpp"
#include "view.hpp"

namespace {

using eadreg::cli::Args;
using eadreg::cli::usage_error;

const char* kUsage =
    "usage:\n"
    "  eadreg register SRC TGT [--weights F] [--threads N] [--json] [pipeline options]\n"
    "  eadreg eval (--kitti ROOT --seq SS [--interval 10] | --pairs FILE --scans DIR)\n"
    "              [--weights F] [--threads N] [--only-coarse] [--no-gmm] [--no-ground-mask] [--K n] [--steps S]\n"
    "              [--clusters J] [--preset kitti|paper] [--limit N] [--json OUT]\n"
    "  eadreg dump (--kitti ROOT --seq SS [--interval 10] | --pairs FILE --scans DIR) --out DIR\n"
    "              [--levels 256,512,1024] [--copies N] [--augment-yaw DEG] [--augment-tilt DEG] [--seed S]\n"
    "              [--radius R] [--bgmm-distance mean|bhattacharyya] [--no-ground-mask] [--ground-band M]\n"
    "pipeline options: --preset kitti|paper --K n --fine-K n --steps S --clusters J --levels 256,512,1024\n"
    "                  --radius R (FPFH, m) --only-coarse --no-gmm --no-ground-mask --ground-band M\n"
    "                  --cliques N (coarse answers found) --hypotheses N (of them refined)\n"
    "                  --support-gate M (ranking them) --icp-normal-radius R --icp-normal-neighbours N\n"
    "                  --min-consistent N --retry-K n (0: no retry) --seed S\n"
    "                  --fine-state real|zero|noise (what F_f sees as C_t; zero/noise are ablations)\n"
    "  eadreg view SRC TGT --out FILE.png|svg [--T F] [--gt F] [--weights F] [--correspondences N]\n"
    "              [--correct-within M] [pipeline options]   (T files: 12 or 16 numbers, row-major)\n"
    "  eadreg odometry (--kitti ROOT --seq SS | --scans DIR) --out POSES.txt [--prior none|constant-velocity]\n"
    "              [--first N] [--last M] [--skip K] [--replace FRAME:SCAN] [--max-gap N] [--json OUT]\n"
    "              [--weights F] [pipeline options]   (docs/odometry.md)\n"
    "scans: KITTI .bin, .ply or .pcd\n";

std::set<std::string> with(std::set<std::string> a, const std::set<std::string>& b) {
  a.insert(b.begin(), b.end());
  return a;
}

void print_transform(const eadreg::Transform& T) {
  for (int r = 0; r < 4; ++r) std::printf("  % .9f % .9f % .9f % .9f\n", T(r, 0), T(r, 1), T(r, 2), T(r, 3));
}

void write_result_json(eadreg::cli::JsonWriter& j, const eadreg::RegistrationResult& r) {
  j.begin_object();
  j.field("status", eadreg::to_string(r.status)).field("message", r.message);
  j.key("T_target_source").begin_array();
  for (int i = 0; i < 4; ++i)
    for (int c = 0; c < 4; ++c) j.value(r.T_target_source(i, c));
  j.end_array();
  j.field("coarse_confidence", r.coarse_confidence).field("fine_confidence", r.fine_confidence);
  j.field("inlier_ratio", r.inlier_ratio).field("structure_ratio", r.structure_ratio);
  j.field("coarse_k", r.coarse_k).field("coarse_hypothesis", r.coarse_hypothesis).field("total_ms", r.total_ms);
  j.key("stage_ms").begin_object();
  for (const auto& s : r.stage_times) j.field(s.stage, s.ms);
  j.end_object().end_object();
}

int cmd_register(const std::vector<std::string>& argv) {
  const Args args(argv, eadreg::cli::pipeline_valued_options(), with(eadreg::cli::pipeline_flags(), {"json"}));
  if (args.positional().size() != 2) throw usage_error("register needs exactly two scans, SRC and TGT");
  const auto source = eadreg::io::read_point_cloud(args.positional()[0]);
  const auto target = eadreg::io::read_point_cloud(args.positional()[1]);
  const auto model = eadreg::Model::load(eadreg::cli::resolve_model_path(args));
  const eadreg::RegistrationResult r = eadreg::align(source.xyz, target.xyz, {model, eadreg::cli::pipeline_options(args)});
  if (args.flag("json")) {
    eadreg::cli::JsonWriter j;
    write_result_json(j, r);
    std::printf("%s\n", j.str().c_str());
  } else {
    std::printf("status: %s%s%s\n", eadreg::to_string(r.status), r.message.empty() ? "" : " - ", r.message.c_str());
    std::printf("T_target_source:\n");
    print_transform(r.T_target_source);
    std::printf("confidence: coarse %.3f, fine %.3f; inlier ratio %.3f, off the ground %.3f (coarse K %d, answer %d)\n",
                r.coarse_confidence, r.fine_confidence, r.inlier_ratio, r.structure_ratio, r.coarse_k, r.coarse_hypothesis);
    std::printf("time: %.1f ms (", r.total_ms);
    for (std::size_t i = 0; i < r.stage_times.size(); ++i)
      std::printf("%s%s %.1f", i ? ", " : "", r.stage_times[i].stage.c_str(), r.stage_times[i].ms);
    std::printf(")\n");
  }
  return r.ok() ? 0 : 1;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

int cmd_eval(const std::vector<std::string>& argv) {
  const Args args(argv, with(eadreg::cli::pipeline_valued_options(), {"kitti", "seq", "interval", "pairs", "scans", "json", "limit"}),
                  eadreg::cli::pipeline_flags());
  if (!args.positional().empty()) throw usage_error("eval takes no positional argument, found '" + args.positional()[0] + "'");
  std::vector<eadreg::cli::PairJob> jobs = eadreg::cli::pair_jobs(args);
  const auto limit = static_cast<std::size_t>(args.integer("limit", 0, 0, 1 << 30));
  if (limit > 0 && jobs.size() > limit) jobs.resize(limit);
  const auto model = eadreg::Model::load(eadreg::cli::resolve_model_path(args));
  const eadreg::Pipeline<> pipeline(model, eadreg::cli::pipeline_options(args));

  std::vector<eadreg::PairMetrics> metrics;
  std::vector<eadreg::RegistrationResult> results;
  std::map<std::string, std::vector<double>> stage_ms;
  eadreg::cli::Progress progress(jobs.size());
  for (const auto& job : jobs) {
    const auto source = eadreg::io::read_point_cloud(job.source_path);
    const auto target = eadreg::io::read_point_cloud(job.target_path);
    eadreg::RegistrationResult r = pipeline.register_pair(source.xyz, target.xyz);
    eadreg::PairMetrics m = eadreg::evaluate_pair(r.T_target_source, job.T_target_source);
    m.time_ms = r.total_ms;
    for (const auto& s : r.stage_times) stage_ms[s.stage].push_back(s.ms);
    metrics.push_back(m);
    results.push_back(std::move(r));
    progress.advance();
  }
  progress.finish();
  const eadreg::MetricsSummary s = eadreg::summarize(metrics);
  std::printf("%-10s | %-16s | %-16s | %-7s | %s\n", "pairs", "RTE (m)", "RRE (deg)", "Recall", "Time (ms, median)");
  std::printf("%-10zu | %.3f +- %.3f   | %.3f +- %.3f   | %5.1f%% | %.1f\n", metrics.size(), s.rte_mean_m, s.rte_std_m,
              s.rre_mean_deg, s.rre_std_deg, 100.0 * s.recall, s.time_median_ms);
  std::printf("stage medians (ms):");
  for (const auto& [name, v] : stage_ms) std::printf(" %s %.1f", name.c_str(), median(v));
  std::printf("\n");
  if (args.has("json")) {
    eadreg::cli::JsonWriter j;
    j.begin_object();
    j.field("pairs", metrics.size()).field("succeeded", s.successes).field("recall", s.recall);
    j.field("rte_mean_m", s.rte_mean_m).field("rte_std_m", s.rte_std_m);
    j.field("rre_mean_deg", s.rre_mean_deg).field("rre_std_deg", s.rre_std_deg);
    j.field("time_median_ms", s.time_median_ms).field("time_mean_ms", s.time_mean_ms);
    j.key("stage_median_ms").begin_object();
    for (const auto& [name, v] : stage_ms) j.field(name, median(v));
    j.end_object();
    j.key("per_pair").begin_array();
    for (std::size_t i = 0; i < jobs.size(); ++i) {
      j.begin_object().field("src", jobs[i].source).field("dst", jobs[i].target);
      j.field("rte_m", metrics[i].rte_m).field("rre_deg", metrics[i].rre_deg).field("ms", metrics[i].time_ms);
      j.field("status", eadreg::to_string(results[i].status)).field("coarse_k", results[i].coarse_k);
      j.field("coarse_hypothesis", results[i].coarse_hypothesis);
      const eadreg::PairMetrics coarse = eadreg::evaluate_pair(results[i].T_coarse, jobs[i].T_target_source);
      j.field("coarse_rte_m", coarse.rte_m).field("coarse_rre_deg", coarse.rre_deg);
      j.field("fine_confidence", results[i].fine_confidence);
      j.field("inlier_ratio", results[i].inlier_ratio).field("structure_ratio", results[i].structure_ratio);
      j.field("weak_direction_support", results[i].weak_direction_support);
      j.field("success", metrics[i].success).end_object();
    }
    j.end_array().end_object();
    const std::string path = args.get("json", "");
    std::FILE* f = std::fopen(path.c_str(), "w");
    if (!f) throw eadreg::io_error(path + ": cannot open for writing");
    std::fprintf(f, "%s\n", j.str().c_str());
    std::fclose(f);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> rest(argv + std::min(argc, 2), argv + argc);
  const std::string command = argc > 1 ? argv[1] : "";
  try {
    if (command == "register") return cmd_register(rest);
    if (command == "eval") return cmd_eval(rest);
    if (command == "dump") return eadreg::cli::cmd_dump(rest);
    if (command == "view") return eadreg::cli::cmd_view(rest);
    if (command == "odometry") return eadreg::cli::cmd_odometry(rest);
    if (command == "-h" || command == "--help" || command == "help") {
      std::printf("%s", kUsage);
      return 0;
    }
    throw usage_error(command.empty() ? "no command given" : "unknown command '" + command + "'");
  } catch (const usage_error& e) {
    std::fprintf(stderr, "eadreg: %s\n%s", e.what(), kUsage);
    return 2;
  } catch (const eadreg::error& e) {
    std::fprintf(stderr, "eadreg: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "eadreg: unexpected error: %s\n", e.what());
    return 1;
  }
}
