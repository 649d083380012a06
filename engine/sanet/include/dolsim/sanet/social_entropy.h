// Hierarchic social entropy (Balch 2000; thesis Sec. 6.8.1, 6.9). The implementation uses Eigen;
// this header does not, so that any layer can include it.
//
// Each agent is a point of its task probabilities except the last one (T4: the probabilities sum
// to 1, so one is redundant) and its x, y position divided by the side of the area: all
// coordinates lie in the unit hypercube. H(d) is the Shannon entropy (bits) of the cluster sizes at
// clustering level d, and S = integral_0^inf H(d) dd.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "dolsim/sanet/sanet_config.h"

namespace dolsim::sanet {

inline constexpr int kEntropyDims = sanet::kNumTasks - 1 + 2;

struct AgentPoint {
  std::array<double, sanet::kNumTasks> p;  // task probabilities, sum 1
  double x_norm;                           // x / area side, in [0, 1]
  double y_norm;
  bool mobile;                             // robots: position free in the upper-bound search
};

// The point of an agent in the clustering space (kEntropyDims coordinates).
std::array<double, kEntropyDims> ClusteringPoint(const AgentPoint& a);

// S of a set of points (row-major, dims coordinates each).
//  kSingleLinkage: H(d) is piecewise constant between the merge heights of the minimum spanning
//    tree (single linkage, i.e. the thesis's "join points no more distant than d"), so S is the
//    exact sum of H times the height increments.
//  kBalchCu: Balch's U-diametric clustering: at level d, clusters are built greedily so that no
//    two members of a cluster are further apart than d (documented in docs/sanet.md); H(d) only
//    changes at pairwise distances, so S is integrated exactly over the sorted breakpoints.
// Identical points give S = 0; S >= 0 always.
double SocialEntropy(std::span<const double> points, int dims, sanet::EntropyMethod method);
double SocialEntropy(std::span<const AgentPoint> agents, sanet::EntropyMethod method);

// H(d) as a step function: H = values[i] for d in [levels[i], levels[i+1]) and 0 after the last
// level (for dendrogram and H(d) plots).
struct EntropyCurve {
  std::vector<double> levels;
  std::vector<double> values;
};
EntropyCurve EntropyCurveOf(std::span<const double> points, int dims, sanet::EntropyMethod method);

// Sec. 6.9 lower bound: S of the agents at their positions with uniform task probabilities.
double EntropyLowerBound(std::span<const AgentPoint> agents, sanet::EntropyMethod method);

// Sec. 6.9 upper-bound estimate: local maxima of S over the positions of mobile agents (within the
// unit square) and every agent's task probabilities (on the simplex), motes' positions fixed,
// from `starts` random initial configurations of `iterations` local-search steps each.
// Deterministic for a given seed.
struct UpperBoundEstimate {
  double median = 0;
  std::vector<double> local_maxima;  // one per start
};
UpperBoundEstimate EstimateEntropyUpperBound(std::span<const AgentPoint> agents,
                                             sanet::EntropyMethod method, int starts,
                                             int iterations, uint64_t seed);

}  // namespace dolsim::sanet
