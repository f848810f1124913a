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
#include <vector>

#include "../map/field.hpp"

namespace {

using blind::Doubles;
using blind::Field;
using blind::Ints;
namespace py = pybind11;

// a Field from DistanceField.arrays()
Field field_of(const py::tuple& f) {
  return Field(f[0].cast<Doubles>(), f[1].cast<Doubles>(), f[2].cast<blind::Floats>(),
               f[3].cast<Doubles>(), f[4].cast<Doubles>(), f[5].cast<Ints>(), f[6].cast<double>(),
               f[7].cast<double>());
}

struct Joint {
  long long parent, index;
  double rot[9], pos[3], axis[3], k[9], kk[9];
  bool prismatic;
};

void matmul(const double* a, const double* b, double* out) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      out[3 * r + c] = a[3 * r] * b[c] + a[3 * r + 1] * b[3 + c] + a[3 * r + 2] * b[6 + c];
}

void matvec(const double* a, const double* v, double* out) {
  for (int r = 0; r < 3; ++r) out[r] = a[3 * r] * v[0] + a[3 * r + 1] * v[1] + a[3 * r + 2] * v[2];
}

class Clearance {
 public:
  Clearance(Ints parents, Doubles rots, Doubles positions, Ints indices, Doubles axes,
            py::array_t<bool> prismatic, Ints sphere_joint, Doubles sphere_local, Doubles radius,
            Ints moving, Ints pairs, Ints body, Ints body_joint, Ints body_field, py::list fields,
            py::tuple map)
      : sphere_joint_(sphere_joint), sphere_local_(sphere_local), radius_(radius),
        moving_(moving), pairs_(pairs), body_(body), body_joint_(body_joint),
        body_field_(body_field), map_(field_of(map)) {
    auto p = parents.unchecked<1>();
    auto r = rots.unchecked<3>();
    auto t = positions.unchecked<2>();
    auto iv = indices.unchecked<1>();
    auto ax = axes.unchecked<2>();
    auto pr = prismatic.unchecked<1>();
    for (py::ssize_t j = 0; j < p.shape(0); ++j) {
      Joint joint{};
      joint.parent = p(j);
      joint.index = iv(j);
      joint.prismatic = pr(j);
      for (int a = 0; a < 3; ++a) {
        joint.pos[a] = t(j, a);
        joint.axis[a] = ax(j, a);
        for (int b = 0; b < 3; ++b) joint.rot[3 * a + b] = r(j, a, b);
      }
      const double* w = joint.axis;
      double k[9] = {0, -w[2], w[1], w[2], 0, -w[0], -w[1], w[0], 0};
      std::copy(k, k + 9, joint.k);
      matmul(k, k, joint.kk);
      chain_.push_back(joint);
    }
    for (auto item : fields) fields_.push_back(field_of(item.cast<py::tuple>()));
  }

  // whether each configuration (m, dof) keeps need_map (per moving sphere) from the map and
  // need_self (per sphere pair, then per body key) between links
  py::array_t<bool> keeps(Doubles qs, Doubles need_map, Doubles need_self) const {
    auto q = qs.unchecked<2>();
    const double* nm = need_map.data();
    const double* ns = need_self.data();
    const py::ssize_t m = q.shape(0), joints = static_cast<py::ssize_t>(chain_.size()) + 1;
    const py::ssize_t spheres = radius_.size();
    py::array_t<bool> out(m);
    auto ok = out.mutable_unchecked<1>();
    std::vector<double> rot(9 * joints), pos(3 * joints), centres(3 * spheres);
    const long long* sj = sphere_joint_.data();
    const double* local = sphere_local_.data();
    const double* radius = radius_.data();
    for (py::ssize_t i = 0; i < m; ++i) {
      // forward kinematics: joint 0 is the base, at the origin
      std::fill(rot.begin(), rot.begin() + 9, 0.0);
      rot[0] = rot[4] = rot[8] = 1.0;
      pos[0] = pos[1] = pos[2] = 0.0;
      for (std::size_t c = 0; c < chain_.size(); ++c) {
        const Joint& jt = chain_[c];
        const double* pr = &rot[9 * jt.parent];
        double base[9], shift[3];
        matmul(pr, jt.rot, base);
        matvec(pr, jt.pos, shift);
        double* rj = &rot[9 * (c + 1)];
        double* pj = &pos[3 * (c + 1)];
        const double angle = q(i, jt.index);
        for (int a = 0; a < 3; ++a) pj[a] = pos[3 * jt.parent + a] + shift[a];
        if (jt.prismatic) {
          double axis[3];
          matvec(base, jt.axis, axis);
          std::copy(base, base + 9, rj);
          for (int a = 0; a < 3; ++a) pj[a] += axis[a] * angle;
        } else {
          double turn[9];
          const double s = std::sin(angle), co = 1.0 - std::cos(angle);
          for (int e = 0; e < 9; ++e) turn[e] = (e % 4 == 0 ? 1.0 : 0.0) + s * jt.k[e] + co * jt.kk[e];
          matmul(base, turn, rj);
        }
      }
      for (py::ssize_t s = 0; s < spheres; ++s) {
        double c[3];
        matvec(&rot[9 * sj[s]], local + 3 * s, c);
        for (int a = 0; a < 3; ++a) centres[3 * s + a] = c[a] + pos[3 * sj[s] + a];
      }
      ok(i) = clear(centres.data(), rot.data(), pos.data(), radius, nm, ns);
    }
    return out;
  }

 private:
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

  std::vector<Joint> chain_;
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
      .def("keeps", &Clearance::keeps, py::arg("qs"), py::arg("need_map"), py::arg("need_self"));
}
