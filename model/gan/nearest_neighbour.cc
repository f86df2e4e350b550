#include "model/gan/nearest_neighbour.h"

#include <algorithm>
#include <limits>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace mixmatch::gan {

double LeaderDistance(const Frames& a, const Frames& b) {
  const Frames& s = a.rows() <= b.rows() ? a : b;
  const Frames& l = a.rows() <= b.rows() ? b : a;
  const int n = static_cast<int>(s.rows()), m = static_cast<int>(l.rows());
  if (n == 0) return m == 0 ? 0.0 : std::numeric_limits<double>::infinity();
  double sum = 0;
  for (int t = 0; t < m; ++t) {
    sum += (s.row(std::min(t, n - 1)) - l.row(t)).cast<double>().squaredNorm();
  }
  return sum / m;
}

std::vector<int> NearestLeaders(const std::vector<MotionSequence>& seqs,
                                const std::vector<int>& pool, const std::vector<int>& queries) {
  std::vector<int> out;
  out.reserve(queries.size());
  for (int q : queries) {
    double best = std::numeric_limits<double>::infinity();
    int arg = -1;
    for (int p : pool) {
      if (seqs[p].class_id != seqs[q].class_id) continue;
      const double d = LeaderDistance(seqs[q].leader_frames(), seqs[p].leader_frames());
      if (d < best) {
        best = d;
        arg = p;
      }
    }
    out.push_back(arg);
  }
  return out;
}

Frames NeighbourFollower(const MotionSequence& neighbour, int frames) {
  const Frames& f = neighbour.follower_frames();
  Frames out(frames, f.cols());
  for (int t = 0; t < frames; ++t) {
    out.row(t) = f.row(std::min<int>(t, static_cast<int>(f.rows()) - 1));
  }
  return out;
}

absl::StatusOr<std::vector<Frames>> NeighbourFollowers(const std::vector<MotionSequence>& seqs,
                                                       const std::vector<int>& pool,
                                                       const std::vector<int>& queries) {
  const std::vector<int> nb = NearestLeaders(seqs, pool, queries);
  std::vector<Frames> out;
  out.reserve(nb.size());
  for (size_t i = 0; i < nb.size(); ++i) {
    const MotionSequence& q = seqs[queries[i]];
    if (nb[i] < 0) {
      return absl::FailedPreconditionError(absl::StrCat(
          "nearest neighbour: no training sequence of class ", q.class_id, " for ", q.id));
    }
    out.push_back(NeighbourFollower(seqs[nb[i]], q.num_frames()));
  }
  return out;
}

}  // namespace mixmatch::gan
