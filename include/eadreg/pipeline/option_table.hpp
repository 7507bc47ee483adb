#pragma once
// Every user-settable PipelineOptions member, once: name (the member path),
// range and help. The CLI's flags (--coarse.k), Python's keywords
// (coarse_k) and validate_pipeline_options' range checks are all derived
// from it; the aliases are the CLI's short flags and Python's other names.
#include <cstdint>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "eadreg/pipeline/option_spec.hpp"

namespace eadreg {
namespace option_builders {

/// `#path, accessor`: the name and a generic lambda returning the member, so that both stay one text.
#define EADREG_OPTION_MEMBER(path) #path, [](auto& o) -> auto& { return o.path; }

constexpr double kNoLimit = std::numeric_limits<double>::infinity();

inline OptionSpec spec(std::string name, OptionType type, std::string help) {
  OptionSpec s;
  s.name = std::move(name);
  s.type = type;
  s.help = std::move(help);
  return s;
}

/// A member stored in the OptionValue as `Stored` (long long, double or bool).
template <class Stored, class Member>
OptionSpec scalar(std::string name, OptionType type, Member member, std::string help) {
  OptionSpec s = spec(std::move(name), type, std::move(help));
  s.set = [member](PipelineOptions& o, const OptionValue& v) {
    auto& m = member(o);
    m = static_cast<std::decay_t<decltype(m)>>(std::get<Stored>(v));
  };
  s.get = [member](const PipelineOptions& o) -> OptionValue { return static_cast<Stored>(member(o)); };
  return s;
}

template <class Member>
OptionSpec integer(std::string name, Member member, long long lo, long long hi, std::string help) {
  OptionSpec s = scalar<long long>(std::move(name), OptionType::integer, member, std::move(help));
  s.int_min = lo, s.int_max = hi;
  return s;
}

template <class Member>
OptionSpec real(std::string name, Member member, double lo, double hi, std::string help) {
  OptionSpec s = scalar<double>(std::move(name), OptionType::real, member, std::move(help));
  s.real_min = lo, s.real_max = hi;
  return s;
}

template <class Member>
OptionSpec boolean(std::string name, Member member, std::string help) {
  return scalar<bool>(std::move(name), OptionType::boolean, member, std::move(help));
}

/// An enum member named by texts: `values` pairs each text with its enumerator.
template <class Member, class Enum>
OptionSpec choice(std::string name, Member member, std::vector<std::pair<std::string, Enum>> values, std::string help) {
  OptionSpec s = spec(std::move(name), OptionType::choice, std::move(help));
  for (const auto& [text, value] : values) s.choices.push_back(text);
  s.set = [member, values](PipelineOptions& o, const OptionValue& v) {
    for (const auto& [text, value] : values) {
      if (text == std::get<std::string>(v)) member(o) = value;
    }
  };
  s.get = [member, values](const PipelineOptions& o) -> OptionValue {
    for (const auto& [text, value] : values) {
      if (member(o) == value) return text;
    }
    return std::string("?");
  };
  return s;
}

/// A std::vector member; `Item` is long long (integer_list) or double (real_list).
template <class Item, class Member>
OptionSpec list(std::string name, Member member, Item lo, Item hi, std::size_t min_items, std::string help) {
  constexpr bool integers = std::is_same_v<Item, long long>;
  OptionSpec s = spec(std::move(name), integers ? OptionType::integer_list : OptionType::real_list, std::move(help));
  if constexpr (integers) {
    s.int_min = lo, s.int_max = hi;
  } else {
    s.real_min = lo, s.real_max = hi;
  }
  s.min_items = min_items;
  s.set = [member](PipelineOptions& o, const OptionValue& v) {
    auto& m = member(o);
    m.clear();
    for (Item x : std::get<std::vector<Item>>(v)) m.push_back(static_cast<typename std::decay_t<decltype(m)>::value_type>(x));
  };
  s.get = [member](const PipelineOptions& o) -> OptionValue {
    std::vector<Item> items;
    for (const auto& x : member(o)) items.push_back(static_cast<Item>(x));
    return items;
  };
  return s;
}

/// A std::optional<float or double> member; none: the model's value.
template <class Member>
OptionSpec optional_real(std::string name, Member member, double lo, double hi, std::string help) {
  OptionSpec s = spec(std::move(name), OptionType::optional_real, std::move(help));
  s.real_min = lo, s.real_max = hi;
  s.set = [member](PipelineOptions& o, const OptionValue& v) {
    auto& m = member(o);
    if (const auto* r = std::get_if<double>(&v)) {
      m = static_cast<typename std::decay_t<decltype(m)>::value_type>(*r);
    } else {
      m.reset();
    }
  };
  s.get = [member](const PipelineOptions& o) -> OptionValue {
    const auto& m = member(o);
    return m ? OptionValue(static_cast<double>(*m)) : OptionValue(std::monostate{});
  };
  return s;
}

/// input.scale: "auto" (automatic) or a fixed scale.
inline OptionSpec scene_scale() {
  OptionSpec s = spec("input.scale", OptionType::auto_or_real,
                      "scene scale: clouds divided by S before the stages; auto follows the smaller scene (1 outdoors)");
  s.real_min = 1e-3, s.real_max = 1e3;
  s.set = [](PipelineOptions& o, const OptionValue& v) {
    o.input.scale.automatic = std::holds_alternative<std::string>(v);
    if (!o.input.scale.automatic) o.input.scale.fixed = std::get<double>(v);
  };
  s.get = [](const PipelineOptions& o) -> OptionValue {
    return o.input.scale.automatic ? OptionValue(std::string("auto")) : OptionValue(o.input.scale.fixed);
  };
  return s;
}

}  // namespace option_builders

namespace detail {

inline void add_general_options(std::vector<OptionSpec>& t) {
  using namespace option_builders;
  const auto max_seed = std::numeric_limits<long long>::max();
  t.push_back(integer(EADREG_OPTION_MEMBER(threads), 1, 256, "threads (OpenMP); the same result for any count"));
  t.push_back(integer(EADREG_OPTION_MEMBER(seed), 0, max_seed, "seed of the subsets and the DDIM noise"));
  t.push_back(list<long long>(EADREG_OPTION_MEMBER(levels), 1, 1000000, 2,
                              "superpoints per level, coarse first, e.g. 1024,1024; none: the model's"));
  t.back().empty_is_default = true;
  t.push_back(list<double>(EADREG_OPTION_MEMBER(descriptor_radii), 0.05, 100.0, 1,
                           "FPFH radius per level, coarse first, the last repeats (m; slow beyond 5)")
                  .cli("radius"));
  t.push_back(optional_real(EADREG_OPTION_MEMBER(detector_sigma_power), 0.01, 16.0,
                            "learned detectors: p of w = 1/(sigma^p + 1e-5); none: the model's")
                  .cli("detector-sigma-power"));
  t.push_back(real(EADREG_OPTION_MEMBER(input.min_scene_std_m), 0.0, 1000.0,
                   "refuse scenes whose largest principal std is below M times the scale (m); 0: never")
                  .cli("min-scene-std").python("min_scene_std_m"));
  t.push_back(real(EADREG_OPTION_MEMBER(input.recentre_beyond_m), 0.0, kNoLimit,
                   "shift both clouds by the target's centroid when it is farther than this (m)"));
  t.push_back(scene_scale().cli("scale").python("scale"));
}

inline void add_heading_options(std::vector<OptionSpec>& t) {
  using namespace option_builders;
  t.push_back(boolean(EADREG_OPTION_MEMBER(heading.enabled),
                      "turn the source towards the target before the global stages (false: as given)"));
  t.push_back(integer(EADREG_OPTION_MEMBER(heading.estimated_headings), 1, 36,
                      "estimated headings tried, best agreeing first"));
  t.push_back(boolean(EADREG_OPTION_MEMBER(heading.then_as_given), "then the source as given"));
  t.push_back(real(EADREG_OPTION_MEMBER(heading.as_given_within_deg), 0.0, 180.0,
                   "an estimated heading within this of 0 is taken as 0 (degrees)"));
  t.push_back(real(EADREG_OPTION_MEMBER(heading.min_separation_deg), 0.0, 180.0,
                   "headings closer than this to one tried are not tried (degrees)"));
  t.push_back(real(EADREG_OPTION_MEMBER(heading.settled_weak_direction_support), 0.0, 1.0,
                   "an ok answer with this weak-direction support ends the search"));
  t.push_back(real(EADREG_OPTION_MEMBER(heading.min_structure_gain), 1.0, 100.0,
                   "an ok answer needs this times another heading's answer's structure support"));
}

inline void add_gmm_options(std::vector<OptionSpec>& t) {
  using namespace option_builders;
  t.push_back(boolean(EADREG_OPTION_MEMBER(gmm.enabled), "the GMM stage (false: the paper's w/o GMM)")
                  .cli("no-gmm", true).python("use_gmm"));
  t.push_back(integer(EADREG_OPTION_MEMBER(gmm.components), 1, 256, "J, the GMM's components (eq. 1)").cli("clusters"));
  t.push_back(boolean(EADREG_OPTION_MEMBER(gmm.mask_ground), "keep ground superpoints out of coarse matching")
                  .cli("no-ground-mask", true).python("mask_ground"));
  t.push_back(real(EADREG_OPTION_MEMBER(gmm.ground.band_m), 0.0, 100.0, "ground: within this height of the ground level (m)")
                  .cli("ground-band").python("ground_band_m"));
}

inline void add_coarse_options(std::vector<OptionSpec>& t) {
  using namespace option_builders;
  t.push_back(integer(EADREG_OPTION_MEMBER(coarse.k), 0, 64, "K of the coarse candidates (eq. 6); 0: the model's").cli("K"));
  t.push_back(boolean(EADREG_OPTION_MEMBER(coarse.use_consistency), "pairwise-consistency gate before eq. 9")
                  .python("use_consistency"));
  t.push_back(integer(EADREG_OPTION_MEMBER(coarse.min_consistent), 1, 10000, "correspondences a coarse answer needs")
                  .cli("min-consistent").python("min_consistent"));
  t.push_back(integer(EADREG_OPTION_MEMBER(coarse.cliques), 1, 64, "coarse answers found (consistency cliques)").cli("cliques"));
  t.push_back(integer(EADREG_OPTION_MEMBER(coarse.hypotheses), 1, 64, "coarse answers refined in turn").cli("hypotheses"));
  t.push_back(real(EADREG_OPTION_MEMBER(coarse.support_gate_m), 0.01, 100.0, "gate of the support ranking them (m)")
                  .cli("support-gate"));
  t.push_back(integer(EADREG_OPTION_MEMBER(coarse.retry_k), 0, 64, "coarse K of the second pass; 0 or <= K: none")
                  .cli("retry-K").python("retry_coarse_k"));
  t.push_back(real(EADREG_OPTION_MEMBER(coarse.upright.max_tilt_deg), 0.0, 180.0,
                   "drop coarse answers tilting the vertical by more (degrees); 180: keep all")
                  .cli("max-tilt").python("max_tilt_deg"));
}

inline void add_fine_options(std::vector<OptionSpec>& t) {
  using namespace option_builders;
  t.push_back(boolean(EADREG_OPTION_MEMBER(fine.enabled), "the fine stage (false: the paper's only coarse)")
                  .cli("only-coarse", true).python("only_coarse", true));
  t.push_back(integer(EADREG_OPTION_MEMBER(fine.k), 0, 64, "K of the fine candidates (eq. 11); 0: the model's").cli("fine-K"));
  t.push_back(integer(EADREG_OPTION_MEMBER(fine.sampling_steps), 0, 1000, "S, DDIM steps per fine level; 0: the model's")
                  .cli("steps").python("sampling_steps"));
  t.push_back(choice(EADREG_OPTION_MEMBER(fine.state),
                     std::vector<std::pair<std::string, FineState>>{
                         {"real", FineState::denoised}, {"zero", FineState::zero}, {"noise", FineState::fresh_noise}},
                     "what F_f sees as C_t (zero, noise: ablations)")
                  .cli("fine-state"));
  t.push_back(integer(EADREG_OPTION_MEMBER(fine.final_solve.iterations), 0, 100,
                      "re-weightings of the fine stage's last solve; 0: eq. 14 alone")
                  .cli("final-reweightings"));
  t.push_back(real(EADREG_OPTION_MEMBER(fine.final_solve.scale), 1e-3, 100.0,
                   "their Geman-McClure scale, in the clouds' units")
                  .cli("final-reweight-scale"));
}

inline void add_dense_options(std::vector<OptionSpec>& t) {
  using namespace option_builders;
  t.push_back(boolean(EADREG_OPTION_MEMBER(dense.enabled), "point-to-plane refinement after the fine stage")
                  .python("dense_refinement"));
  t.push_back(choice(EADREG_OPTION_MEMBER(dense.normal_method),
                     std::vector<std::pair<std::string, RefinementNormals>>{
                         {"points", RefinementNormals::nearest_points}, {"voxels", RefinementNormals::voxel_moments}},
                     "target normals: per point, or per voxel of pooled moments")
                  .cli("icp-normals").python("icp_normals"));
  t.push_back(real(EADREG_OPTION_MEMBER(dense.normals.neighbourhood.radius), 0.05, 100.0,
                   "normals from neighbours closer than this (m), both methods")
                  .then([](PipelineOptions& o) { o.dense.voxel_normals.radius = o.dense.normals.neighbourhood.radius; })
                  .cli("icp-normal-radius").python("icp_normal_radius"));
  t.push_back(integer(EADREG_OPTION_MEMBER(dense.normals.neighbourhood.max_neighbours), 3, 4096,
                      "points: the nearest points per normal")
                  .cli("icp-normal-neighbours").python("icp_normal_neighbours"));
  t.push_back(real(EADREG_OPTION_MEMBER(dense.voxel_normals.voxel), 0.05, 100.0, "voxels: the voxel edge (m)")
                  .cli("icp-normal-voxel").python("icp_normal_voxel"));
  t.push_back(integer(EADREG_OPTION_MEMBER(dense.voxel_normals.neighbour_voxels), 1, 4096, "voxels: voxels pooled per normal")
                  .cli("icp-normal-voxels").python("icp_normal_voxels"));
  t.push_back(real(EADREG_OPTION_MEMBER(dense.voxel_normals.min_spread_ratio), 0.0, 1.0,
                   "voxels: no normal where the neighbourhood is a line (middle/largest eigenvalue below this)")
                  .cli("icp-normal-min-spread").python("icp_normal_min_spread"));
  t.push_back(integer(EADREG_OPTION_MEMBER(dense.max_target_points), 0, 1LL << 30,
                      "refinement targets, an even stride through the target; 0: all")
                  .cli("icp-target-points").python("icp_target_points"));
  t.push_back(integer(EADREG_OPTION_MEMBER(dense.local_minimum_restarts), 0, 100,
                      "restarts from a better supported pose found next to the answer"));
  t.push_back(integer(EADREG_OPTION_MEMBER(dense.unconverged_rounds), 0, 100,
                      "refinement rounds added while the pose still moves"));
}

/// The superpoint verifier's thresholds (the final check without the dense refinement).
inline void add_superpoint_check_options(std::vector<OptionSpec>& t) {
  using namespace option_builders;
  const auto threshold = [&t](std::string name, auto member, const char* what, const char* alias) {
    t.push_back(real(std::move(name), member, -1.0, 1.0, std::string(what) + "; negative: the model's calibration").cli(alias));
  };
  threshold(EADREG_OPTION_MEMBER(superpoint_check.min_fine_confidence), "least mean confidence of the last fine step",
            "verify-confidence");
  threshold(EADREG_OPTION_MEMBER(superpoint_check.min_inlier_ratio), "least share of inlier superpoints", "verify-inliers");
  threshold(EADREG_OPTION_MEMBER(superpoint_check.min_structure_ratio), "least share of inliers off the ground",
            "verify-structure");
  threshold(EADREG_OPTION_MEMBER(superpoint_check.min_weak_direction), "least share of inliers facing the weakest direction",
            "verify-weak");
  t.push_back(real(EADREG_OPTION_MEMBER(superpoint_check.min_scene_scale), 0.0, 1.0,
                   "answers of scenes at a smaller scale (rooms) are not ok; 0: keep them"));
}

}  // namespace detail

/// Every user-settable option, in the order of PipelineOptions' groups.
inline const std::vector<OptionSpec>& pipeline_option_table() {
  static const std::vector<OptionSpec> table = [] {
    std::vector<OptionSpec> t;
    detail::add_general_options(t);
    detail::add_heading_options(t);
    detail::add_gmm_options(t);
    detail::add_coarse_options(t);
    detail::add_fine_options(t);
    detail::add_dense_options(t);
    detail::add_superpoint_check_options(t);
    return t;
  }();
  return table;
}

#undef EADREG_OPTION_MEMBER

}  // namespace eadreg
