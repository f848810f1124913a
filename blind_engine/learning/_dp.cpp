// QSolver's exact DP (blind_engine/learning/likelihood.py) for a batch of rewards laid out
// edge-major, (E, C): Q(e) = R(e) + V(dst e), V(s) = max of Q over the edges leaving s, V = 0
// where no edge leaves. The edges come grouped by source and ordered by source height, so one
// pass in edge order reads only finished values. numpy's passes per height (a segmented
// reduction on the workspace grid) cost PolicyWalk ~0.5 ms a proposal there; this mirrors them
// operation for operation (one addition per Q, numpy.maximum's NaN rule and tie order), so
// the values are the same to the bit (tests/blind_engine/learning/test_birl.py).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

namespace {

namespace py = pybind11;
using Doubles = py::array_t<double, py::array::c_style | py::array::forcecast>;
using Ints = py::array_t<long long, py::array::c_style | py::array::forcecast>;

// Q (E, C) and V (n_nodes, C) of edge-major rewards (E, C) on the edges src -> dst
std::pair<Doubles, Doubles> q_values(Doubles reward, Ints src, Ints dst, long long n_nodes) {
  if (reward.ndim() != 2 || src.ndim() != 1 || dst.ndim() != 1 || src.shape(0) != dst.shape(0) ||
      reward.shape(0) != src.shape(0)) {
    throw std::invalid_argument("q_values needs reward (E, C) and src, dst (E,)");
  }
  const long long E = reward.shape(0), C = reward.shape(1);
  Doubles Q({E, C});
  Doubles V({n_nodes, C});
  const double* r = reward.data();
  const long long* s = src.data();
  const long long* d = dst.data();
  double* q = Q.mutable_data();
  double* v = V.mutable_data();
  std::fill(v, v + n_nodes * C, 0.0);
  for (long long e = 0; e < E; ++e) {
    if (s[e] < 0 || s[e] >= n_nodes || d[e] < 0 || d[e] >= n_nodes) {
      throw std::out_of_range("edge " + std::to_string(e) + " names a node outside 0.." +
                              std::to_string(n_nodes - 1));
    }
    const double* re = r + e * C;
    const double* vd = v + d[e] * C;
    double* qe = q + e * C;
    double* vs = v + s[e] * C;
    const bool first = e == 0 || s[e] != s[e - 1];
    for (long long c = 0; c < C; ++c) {
      qe[c] = re[c] + vd[c];
      // numpy.maximum(acc, x): NaN if either is, else x only where it is greater
      if (first || std::isnan(qe[c]) || qe[c] > vs[c]) {
        vs[c] = qe[c];
      }
    }
  }
  return {Q, V};
}

}  // namespace

PYBIND11_MODULE(_dp, module) {
  module.doc() = "Exact Q* on a task DAG for a batch of edge rewards (compiled).";
  module.def("q_values", &q_values, py::arg("reward"), py::arg("src"), py::arg("dst"),
             py::arg("n_nodes"));
}
