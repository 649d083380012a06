// Hierarchic social entropy (Balch 2000; thesis Sec. 6.8.1, Eq. 6.7-6.8) and its Sec. 6.9 bounds.
//
// Both clustering methods are agglomerative hierarchies, so H(d) is a step function that changes
// only at the merge heights h_1 <= ... <= h_{n-1} (each a pairwise distance), and
//   S = sum_k H_k * (h_{k+1} - h_k)    with H_0 = log2(n) on [0, h_1) and H = 0 after h_{n-1},
// which is exact (no quadrature).
//
// kSingleLinkage: the thesis's "join the points no more distant than d" is the transitive closure
// of the threshold graph, i.e. single linkage; its merge heights are the minimum spanning tree's
// edge weights (Prim, O(n^2) on the dense distance matrix), applied in increasing order with a
// union-find to track cluster sizes.
//
// kBalchCu: Balch (2000) clusters with U-diametric classes: a clustering at level d is Cu(d) when
// every class has diameter <= d (all members pairwise within d). His paper could not be consulted
// here (the search tool found only a 2005 R-help thread computing his candidate classes as the
// d-neighbourhoods of each point, overlapping, redundant ones removed, without saying how a
// partition is then chosen). A Cu(d) partition is not unique, and the one with fewest classes is a
// minimum clique cover (NP-hard), so we use the standard deterministic construction: complete
// linkage (farthest neighbour) agglomeration. Its partition at level d (all merges with height
// <= d applied) has every diameter <= d, its heights are pairwise distances and non-decreasing, and
// ties are broken by the lowest (i, j) index pair. O(n^3) with Lance-Williams max updates.
//
// The hot path (one S evaluation) allocates nothing: all buffers live in a Workspace that the
// upper-bound search reuses for its ~16000 evaluations.
#include "dolsim/sanet/social_entropy.h"

#include <Eigen/Core>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>

#include "dolsim/core/random.h"

namespace dolsim::sanet {
namespace {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Scratch for one S evaluation of n points; sized once, reused.
class Workspace {
 public:
  Workspace(int n, int dims) : n_(n), dims_(dims) {
    coords_.setZero(n, dims);
    dist_.setZero(n, n);
    work_.setZero(n, n);
    saved_row_.setZero(n);
    key_.resize(n);
    from_.resize(n);
    in_tree_.resize(n);
    merges_.resize(n > 0 ? n - 1 : 0);
    edges_.resize(n > 0 ? n - 1 : 0);
    uf_parent_.resize(n);
    uf_size_.resize(n);
    active_.resize(n);
    slog_.resize(n + 1);
    for (int s = 0; s <= n; ++s) slog_[s] = s > 0 ? s * std::log2(static_cast<double>(s)) : 0.0;
  }

  int n() const { return n_; }
  int dims() const { return dims_; }
  RowMatrix& coords() { return coords_; }

  // Distances from coords(), all pairs.
  void ComputeAllDistances() {
    for (int i = 0; i < n_; ++i) {
      dist_(i, i) = 0;
      for (int j = i + 1; j < n_; ++j) {
        const double d = (coords_.row(i) - coords_.row(j)).norm();
        dist_(i, j) = d;
        dist_(j, i) = d;
      }
    }
  }
  // Distances of point i after coords().row(i) changed: O(n * dims).
  void UpdateDistancesOf(int i) {
    for (int j = 0; j < n_; ++j) {
      if (j == i) continue;
      const double d = (coords_.row(i) - coords_.row(j)).norm();
      dist_(i, j) = d;
      dist_(j, i) = d;
    }
  }
  // Saves / restores row i of the distance matrix (the column is its mirror), for rejected moves.
  void SaveRow(int i) {
    saved_index_ = i;
    saved_row_ = dist_.row(i);
  }
  void RestoreRow() {
    const int i = saved_index_;
    dist_.row(i) = saved_row_;
    dist_.col(i) = saved_row_.transpose();
  }

  // S of the current distances; fills *curve (H(d) steps) if non-null. No allocation unless
  // curve is non-null.
  double Entropy(sanet::EntropyMethod method, EntropyCurve* curve) {
    if (n_ <= 1) {
      if (curve != nullptr && n_ == 1) {
        curve->levels.assign(1, 0.0);
        curve->values.assign(1, 0.0);
      }
      return 0.0;
    }
    if (method == sanet::EntropyMethod::kSingleLinkage) {
      SingleLinkageMerges();
    } else {
      CompleteLinkageMerges();
    }
    return Integrate(curve);
  }

 private:
  struct Edge {
    double h;
    int a, b;
  };
  struct MergeRecord {  // one merge of the hierarchy: its height and the two cluster sizes
    double h;
    int size_a, size_b;
  };

  // Prim on the dense matrix; then the MST edges sorted by weight (ties by endpoints, so the
  // order is deterministic). Kruskal over the MST edges reproduces the single-linkage hierarchy.
  void SingleLinkageMerges() {
    const double inf = std::numeric_limits<double>::infinity();
    for (int i = 0; i < n_; ++i) {
      key_[i] = inf;
      from_[i] = -1;
      in_tree_[i] = 0;
    }
    int current = 0;
    in_tree_[0] = 1;
    for (int k = 0; k < n_ - 1; ++k) {
      int best = -1;
      double best_key = inf;
      const double* row = dist_.data() + static_cast<ptrdiff_t>(current) * n_;
      for (int j = 0; j < n_; ++j) {
        if (in_tree_[j]) continue;
        if (row[j] < key_[j]) {
          key_[j] = row[j];
          from_[j] = current;
        }
        if (key_[j] < best_key || best < 0) {
          best_key = key_[j];
          best = j;
        }
      }
      in_tree_[best] = 1;
      edges_[k] = Edge{best_key, std::min(best, from_[best]), std::max(best, from_[best])};
      current = best;
    }
    std::sort(edges_.begin(), edges_.end(), [](const Edge& x, const Edge& y) {
      if (x.h != y.h) return x.h < y.h;
      if (x.a != y.a) return x.a < y.a;
      return x.b < y.b;
    });
    for (int i = 0; i < n_; ++i) {
      uf_parent_[i] = i;
      uf_size_[i] = 1;
    }
    for (int k = 0; k < n_ - 1; ++k) {
      const int ra = Find(edges_[k].a);
      const int rb = Find(edges_[k].b);
      assert(ra != rb);
      merges_[k] = MergeRecord{edges_[k].h, uf_size_[ra], uf_size_[rb]};
      if (uf_size_[ra] < uf_size_[rb]) {
        uf_parent_[ra] = rb;
        uf_size_[rb] += uf_size_[ra];
      } else {
        uf_parent_[rb] = ra;
        uf_size_[ra] += uf_size_[rb];
      }
    }
  }

  // Complete linkage: repeatedly merge the two active clusters with the smallest diameter of
  // their union (= max pairwise distance across them); work_ holds those cluster distances.
  // Each active row keeps its nearest active neighbour (nn_, smallest index on ties). Merging
  // only increases distances to the merged cluster, so only rows whose neighbour was one of the
  // two merged clusters need a rescan: O(n^2) in practice. The chosen pair is the
  // lexicographically smallest (i < j) pair at the minimum distance.
  // Inactive clusters and the diagonal hold +inf in work_, so scans and updates need no tests.
  void CompleteLinkageMerges() {
    const double inf = std::numeric_limits<double>::infinity();
    work_ = dist_;
    work_.diagonal().setConstant(inf);
    for (int i = 0; i < n_; ++i) {
      active_[i] = 1;
      uf_size_[i] = 1;
    }
    for (int i = 0; i < n_; ++i) RescanNearest(i);
    for (int k = 0; k < n_ - 1; ++k) {
      int bi = -1;
      for (int i = 0; i < n_; ++i) {
        if (active_[i] && (bi < 0 || key_[i] < key_[bi])) bi = i;
      }
      const int bj = from_[bi];
      assert(bj > bi);
      merges_[k] = MergeRecord{key_[bi], uf_size_[bi], uf_size_[bj]};
      uf_size_[bi] += uf_size_[bj];
      active_[bj] = 0;
      // Lance-Williams for complete linkage: d(bi + bj, m) = max(d(bi, m), d(bj, m)).
      work_.row(bi) = work_.row(bi).cwiseMax(work_.row(bj));
      work_.row(bj).setConstant(inf);
      work_.col(bi) = work_.row(bi).transpose();
      work_.col(bj).setConstant(inf);
      for (int m = 0; m < n_; ++m) {
        if (active_[m] && (m == bi || from_[m] == bi || from_[m] == bj)) RescanNearest(m);
      }
    }
  }
  void RescanNearest(int i) {
    const double* row = work_.data() + static_cast<ptrdiff_t>(i) * n_;
    int best = 0;
    for (int j = 1; j < n_; ++j) best = row[j] < row[best] ? j : best;
    key_[i] = row[best];
    from_[i] = best;
  }

  // Eq. 6.7 with K = 1, incrementally: H = log2(n) - (1/n) sum_i s_i log2 s_i; a merge of sizes
  // a and b changes the sum by slog(a+b) - slog(a) - slog(b). Merges at equal heights are applied
  // together, so the curve has one level per distinct height.
  double Integrate(EntropyCurve* curve) {
    const double inv_n = 1.0 / n_;
    const double log_n = std::log2(static_cast<double>(n_));
    double sum_slog = 0;  // all singletons
    double s = 0;
    double level = 0;  // start of the current step
    if (curve != nullptr) {
      curve->levels.clear();
      curve->values.clear();
    }
    int k = 0;
    const int merges = n_ - 1;
    // Merges at height <= 0 (identical points) are already joined at d = 0.
    while (k < merges && merges_[k].h <= 0) ApplyMerge(merges_[k++], sum_slog);
    auto entropy = [&] { return std::max(0.0, log_n - inv_n * sum_slog); };
    double h_now = entropy();
    if (curve != nullptr) {
      curve->levels.push_back(0.0);
      curve->values.push_back(h_now);
    }
    while (k < merges) {
      const double height = merges_[k].h;
      s += h_now * (height - level);
      level = height;
      while (k < merges && merges_[k].h == height) ApplyMerge(merges_[k++], sum_slog);
      h_now = k == merges ? 0.0 : entropy();
      if (curve != nullptr) {
        curve->levels.push_back(level);
        curve->values.push_back(h_now);
      }
    }
    return s;
  }

  void ApplyMerge(const MergeRecord& m, double& sum_slog) const {
    sum_slog += slog_[m.size_a + m.size_b] - slog_[m.size_a] - slog_[m.size_b];
  }

  int Find(int i) {
    while (uf_parent_[i] != i) {
      uf_parent_[i] = uf_parent_[uf_parent_[i]];
      i = uf_parent_[i];
    }
    return i;
  }

  int n_;
  int dims_;
  RowMatrix coords_;
  RowMatrix dist_;
  RowMatrix work_;
  Eigen::RowVectorXd saved_row_;
  int saved_index_ = 0;
  std::vector<double> key_;
  std::vector<int> from_;
  std::vector<char> in_tree_;
  std::vector<MergeRecord> merges_;
  std::vector<Edge> edges_;
  std::vector<int> uf_parent_;
  std::vector<int> uf_size_;
  std::vector<char> active_;
  std::vector<double> slog_;
};

Workspace FromPoints(std::span<const double> points, int dims) {
  assert(dims > 0 && points.size() % static_cast<size_t>(dims) == 0);
  const int n = static_cast<int>(points.size() / static_cast<size_t>(dims));
  Workspace ws(n, dims);
  for (int i = 0; i < n; ++i) {
    for (int c = 0; c < dims; ++c) ws.coords()(i, c) = points[static_cast<size_t>(i) * dims + c];
  }
  ws.ComputeAllDistances();
  return ws;
}

void WriteAgent(Workspace& ws, int i, const AgentPoint& a) {
  const auto p = ClusteringPoint(a);
  for (int c = 0; c < kEntropyDims; ++c) ws.coords()(i, c) = p[c];
}

Workspace FromAgents(std::span<const AgentPoint> agents) {
  const int n = static_cast<int>(agents.size());
  Workspace ws(n, kEntropyDims);
  for (int i = 0; i < n; ++i) WriteAgent(ws, i, agents[i]);
  ws.ComputeAllDistances();
  return ws;
}

// Euclidean projection onto the probability simplex (Held, Wolfe & Crowder 1974; sort-based).
void ProjectToSimplex(std::array<double, sanet::kNumTasks>& v) {
  std::array<double, sanet::kNumTasks> u = v;
  std::sort(u.begin(), u.end(), [](double a, double b) { return a > b; });
  double cumulative = 0;
  double theta = 0;
  for (int j = 0; j < sanet::kNumTasks; ++j) {
    cumulative += u[j];
    const double t = (cumulative - 1.0) / (j + 1);
    if (u[j] - t > 0) theta = t;
  }
  double sum = 0;
  for (double& x : v) {
    x = std::max(0.0, x - theta);
    sum += x;
  }
  for (double& x : v) x /= sum;  // removes rounding drift; sum > 0 by construction
}

// Uniform on the simplex: normalised i.i.d. exponentials (Rng's own transforms, never std::).
void UniformOnSimplex(Rng& rng, std::array<double, sanet::kNumTasks>& p) {
  double sum = 0;
  for (double& x : p) {
    x = -std::log(1.0 - rng.Uniform());  // Exp(1); 1 - U in (0, 1]
    sum += x;
  }
  if (sum <= 0) {
    p.fill(1.0 / sanet::kNumTasks);
    return;
  }
  for (double& x : p) x /= sum;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t m = v.size() / 2;
  return v.size() % 2 == 1 ? v[m] : 0.5 * (v[m - 1] + v[m]);
}

// Local-search step sizes: geometric decay from kSigmaStart to kSigmaEnd over the iterations.
constexpr double kSigmaStart = 0.25;
constexpr double kSigmaEnd = 0.005;

}  // namespace

std::array<double, kEntropyDims> ClusteringPoint(const AgentPoint& a) {
  std::array<double, kEntropyDims> out{};
  for (int t = 0; t < sanet::kNumTasks - 1; ++t) out[t] = a.p[t];
  out[sanet::kNumTasks - 1] = a.x_norm;
  out[sanet::kNumTasks] = a.y_norm;
  return out;
}

double SocialEntropy(std::span<const double> points, int dims, sanet::EntropyMethod method) {
  Workspace ws = FromPoints(points, dims);
  return ws.Entropy(method, nullptr);
}

double SocialEntropy(std::span<const AgentPoint> agents, sanet::EntropyMethod method) {
  Workspace ws = FromAgents(agents);
  return ws.Entropy(method, nullptr);
}

EntropyCurve EntropyCurveOf(std::span<const double> points, int dims,
                            sanet::EntropyMethod method) {
  EntropyCurve curve;
  Workspace ws = FromPoints(points, dims);
  ws.Entropy(method, &curve);
  return curve;
}

double EntropyLowerBound(std::span<const AgentPoint> agents, sanet::EntropyMethod method) {
  std::vector<AgentPoint> uniform(agents.begin(), agents.end());
  for (auto& a : uniform) a.p.fill(1.0 / sanet::kNumTasks);
  return SocialEntropy(std::span<const AgentPoint>(uniform), method);
}

// Sec. 6.9. Each start draws mobile agents' positions uniformly in the unit square and every
// agent's task probabilities uniformly on the simplex (motes keep their positions), then runs a
// deterministic first-improvement hill climb: each iteration picks one agent, adds N(0, sigma^2)
// to its task probabilities (projected back onto the simplex) and, if mobile, to its position
// (clamped to the square), and keeps the move iff S strictly increases. sigma decays
// geometrically from 0.25 to 0.005. Start k draws from Rng::Stream(seed, k).
UpperBoundEstimate EstimateEntropyUpperBound(std::span<const AgentPoint> agents,
                                             sanet::EntropyMethod method, int starts,
                                             int iterations, uint64_t seed) {
  UpperBoundEstimate out;
  const int n = static_cast<int>(agents.size());
  if (n <= 1 || starts <= 0) {
    out.local_maxima.assign(std::max(0, starts), 0.0);
    return out;
  }
  Workspace ws(n, kEntropyDims);
  std::vector<AgentPoint> state(agents.begin(), agents.end());
  out.local_maxima.reserve(starts);
  const double decay =
      iterations > 1 ? std::pow(kSigmaEnd / kSigmaStart, 1.0 / (iterations - 1)) : 1.0;
  for (int start = 0; start < starts; ++start) {
    Rng rng = Rng::Stream(seed, static_cast<uint64_t>(start));
    for (int i = 0; i < n; ++i) {
      state[i] = agents[i];
      if (state[i].mobile) {
        state[i].x_norm = rng.Uniform();
        state[i].y_norm = rng.Uniform();
      }
      UniformOnSimplex(rng, state[i].p);
      WriteAgent(ws, i, state[i]);
    }
    ws.ComputeAllDistances();
    double best = ws.Entropy(method, nullptr);
    double sigma = kSigmaStart;
    for (int it = 0; it < iterations; ++it, sigma *= decay) {
      const int i = static_cast<int>(rng.Next() % static_cast<uint64_t>(n));
      const AgentPoint previous = state[i];
      AgentPoint& a = state[i];
      for (double& x : a.p) x += sigma * rng.Normal();
      ProjectToSimplex(a.p);
      if (a.mobile) {
        a.x_norm = std::clamp(a.x_norm + sigma * rng.Normal(), 0.0, 1.0);
        a.y_norm = std::clamp(a.y_norm + sigma * rng.Normal(), 0.0, 1.0);
      }
      ws.SaveRow(i);
      WriteAgent(ws, i, a);
      ws.UpdateDistancesOf(i);
      const double s = ws.Entropy(method, nullptr);
      if (s > best) {
        best = s;
      } else {
        a = previous;
        WriteAgent(ws, i, a);
        ws.RestoreRow();
      }
    }
    out.local_maxima.push_back(best);
  }
  out.median = Median(out.local_maxima);
  return out;
}

}  // namespace dolsim::sanet
