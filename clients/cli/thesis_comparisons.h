// The comparisons the thesis reports for each kind of prey-retrieval experiment (its footnotes),
// shared by `dolsim report` and `dolsim reproduce`.
#pragma once

#include <string>
#include <vector>

#include "dolsim/v1/analysis_service.pb.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::cli {

// What a prey-retrieval experiment is, from its spec's factors.
struct ExperimentKind {
  bool learning_vs_control = false;  // VD and ALWAYS_OUT (Ch. 4)
  bool three_rules = false;          // VD, ALLIANCE, LI (Ch. 5)
  bool heterogeneous = false;        // speed-factor pool (Sec. 4.10)
  bool dynamic = false;              // density changes (Sec. 4.11, 5.8)
  bool fittable = false;             // >= 2 densities and >= 2 group sizes
};

// `policies`: the spec's RestPolicy names.
ExperimentKind KindOf(const dolsim::v1::ForagingSpec& foraging,
                      const std::vector<std::string>& policies);

// The spec's policies as RestPolicy names.
std::vector<std::string> PolicyNames(const dolsim::v1::ForagingSpec& foraging);

// The comparisons the thesis reports for this kind of experiment, labelled with the thesis's
// section and footnote ("5.6.3 fn.10"): Sec. 4.8.3 fn. 7-10, Sec. 5.6.3 fn. 9-14, Sec. 4.10.3
// fn. 12-13; for other designs, the first policy's efficiency against each other one.
std::vector<dolsim::v1::Comparison> ThesisComparisons(const ExperimentKind& kind,
                                                      const std::vector<std::string>& policies);

}  // namespace dolsim::cli
