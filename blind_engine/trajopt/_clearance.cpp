// Whether configurations keep their distances to the map and between links: the validity check
// of the sampled initialisation (blind_engine/trajopt/sampled.py), compiled because OMPL asks
// for one edge at a time and numpy's per-call cost (~0.6 ms) dominated those small batches.
//
// It mirrors the numpy code it replaces, decision for decision: the batched kinematics of
// blind_engine/robot/kinematics.py (joint placements, Rodrigues rotations, sphere centres), and
// DistanceField.at_least / FieldStack.at_least of blind_engine/map/distance_field.py (the
// nearest voxel centre's value decides unless the point lies within half a voxel diagonal of
// the threshold; then the exact distance to the closest of the 8 surrounding centres' nearest
// voxel boxes). tests/blind_engine/trajopt/test_sampled.py checks it against that code.
#include <stdexcept>
#include <vector>

#include "../map/field.hpp"
#include "../robot/chain.hpp"

namespace {

using blind::Chain;
using blind::Doubles;
using blind::Field;
using blind::field_of;
using blind::Ints;
namespace py = pybind11;

class Clearance {
 public:
  Clearance(Ints parents, Doubles rots, Doubles positions, Ints indices, Doubles axes,
            py::array_t<bool> prismatic, Ints sphere_joint, Doubles sphere_local, Doubles radius,
            Ints moving, Ints pairs, Ints body, Ints body_joint, Ints body_field, py::list fields,
            py::tuple map)
      : chain_(parents, rots, positions, indices, axes, prismatic), sphere_joint_(sphere_joint),
        sphere_local_(sphere_local), radius_(radius), moving_(moving), pairs_(pairs), body_(body),
        body_joint_(body_joint), body_field_(body_field), map_(field_of(map)) {
    for (auto item : fields) fields_.push_back(field_of(item.cast<py::tuple>()));
  }

  // whether each configuration (m, dof) keeps need_map (per moving sphere) from the map and
  // need_self (per sphere pair, then per body key) between links
  py::array_t<bool> keeps(Doubles qs, Doubles need_map, Doubles need_self) const {
    auto q = qs.unchecked<2>();
    const py::ssize_t m = q.shape(0);
    py::array_t<bool> out(m);
    auto ok = out.mutable_unchecked<1>();
    Scratch scratch(*this);
    for (py::ssize_t i = 0; i < m; ++i)
      ok(i) = keeps_one(q.data(i, 0), need_map.data(), need_self.data(), scratch);
    return out;
  }

  // whether the states a + (k / n) (b - a), k = 1..n, of an edge all keep their distances
  // (as `keeps` decides each, from the same arithmetic as numpy's interpolation): every fourth
  // and the last first, then the others, stopping at the first that does not, since most edges
  // the sampler tries are blocked and tell so early
  bool keeps_edge(Doubles a, Doubles b, long long n, Doubles need_map, Doubles need_self) const {
    const py::ssize_t dof = a.size();
    if (b.size() != dof || n < 1) throw std::invalid_argument("keeps_edge: a, b or n invalid");
    const double *pa = a.data(), *pb = b.data();
    std::vector<double> delta(dof), q(dof);
    for (py::ssize_t d = 0; d < dof; ++d) delta[d] = pb[d] - pa[d];
    Scratch scratch(*this);
    for (const bool coarse : {true, false}) {
      for (long long k = 1; k <= n; ++k) {
        if ((k % 4 == 0 || k == n) != coarse) continue;
        const double t = static_cast<double>(k) / static_cast<double>(n);
        for (py::ssize_t d = 0; d < dof; ++d) q[d] = pa[d] + t * delta[d];
        if (!keeps_one(q.data(), need_map.data(), need_self.data(), scratch)) return false;
      }
    }
    return true;
  }

 private:
  // per-call buffers of joint placements and sphere centres
  struct Scratch {
    explicit Scratch(const Clearance& c)
        : rot(9 * c.chain_.joints()), pos(3 * c.chain_.joints()), centres(3 * c.radius_.size()) {}
    std::vector<double> rot, pos, centres;
  };

  bool keeps_one(const double* q, const double* need_map, const double* need_self,
                 Scratch& s) const {
    chain_.forward(q, s.rot.data(), s.pos.data());
    Chain::place(s.rot.data(), s.pos.data(), sphere_joint_.data(), sphere_local_.data(),
                 radius_.size(), s.centres.data());
    return clear(s.centres.data(), s.rot.data(), s.pos.data(), radius_.data(), need_map, need_self);
  }

  bool clear(const double* centres, const double* rot, const double* pos, const double* radius,
             const double* need_map, const double* need_self) const {
    const long long* mv = moving_.data();
    for (py::ssize_t k = 0; k < moving_.size(); ++k) {
      const long long s = mv[k];
      if (!map_.at_least(centres + 3 * s, need_map[k] + radius[s])) return false;
    }
    const long long* pr = pairs_.data();
    const py::ssize_t n_pairs = pairs_.shape(0);
    for (py::ssize_t k = 0; k < n_pairs; ++k) {
      const double* a = centres + 3 * pr[2 * k];
      const double* b = centres + 3 * pr[2 * k + 1];
      double d = std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                           (a[2] - b[2]) * (a[2] - b[2]));
      if (d - radius[pr[2 * k]] - radius[pr[2 * k + 1]] < need_self[k]) return false;
    }
    const long long* bs = body_.data();
    const long long* bj = body_joint_.data();
    const long long* bf = body_field_.data();
    for (py::ssize_t k = 0; k < body_.size(); ++k) {
      const double* r = rot + 9 * bj[k];
      const double* t = pos + 3 * bj[k];
      const double* c = centres + 3 * bs[k];
      double d[3] = {c[0] - t[0], c[1] - t[1], c[2] - t[2]}, p[3];
      for (int a = 0; a < 3; ++a) p[a] = r[a] * d[0] + r[3 + a] * d[1] + r[6 + a] * d[2];
      if (!fields_[bf[k]].at_least(p, need_self[n_pairs + k] + radius[bs[k]])) return false;
    }
    return true;
  }

  Chain chain_;
  Ints sphere_joint_;
  Doubles sphere_local_, radius_;
  Ints moving_, pairs_, body_, body_joint_, body_field_;
  std::vector<Field> fields_;
  Field map_;
};

}  // namespace

PYBIND11_MODULE(_clearance, module) {
  module.doc() = "Clearance of configurations to a voxel map and between links (compiled).";
  py::class_<Clearance>(module, "Clearance")
      .def(py::init<Ints, Doubles, Doubles, Ints, Doubles, py::array_t<bool>, Ints, Doubles,
                    Doubles, Ints, Ints, Ints, Ints, Ints, py::list, py::tuple>())
      .def("keeps", &Clearance::keeps, py::arg("qs"), py::arg("need_map"), py::arg("need_self"))
      .def("keeps_edge", &Clearance::keeps_edge, py::arg("a"), py::arg("b"), py::arg("n"),
           py::arg("need_map"), py::arg("need_self"));
}
