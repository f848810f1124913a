// SelfCollision's distances (blind_engine/robot/self_collision.py): the cheap lower bounds that
// choose which contacts it evaluates (sphere pair distances and the body fields' centre bounds
// at every configuration, and along each segment the 1-Lipschitz bound
// (f_a + f_b - |r_b - r_a|) / 2), and the chosen contacts themselves. numpy's passes over every
// (configuration, key) cost ~6 ms a Stove evaluation (41 x 1292 keys) for a few hundred
// survivors, and its per-field gathers ~1 ms more; one pass here mirrors that arithmetic
// operation for operation, sums in numpy's order included
// (tests/blind_engine/robot/test_self_collision.py checks it bit for bit).
#include <pybind11/stl.h>

#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <vector>

#include "../map/field.hpp"

namespace {

using blind::Doubles;
using blind::Field;
using blind::field_of;
using blind::Ints;
namespace py = pybind11;

using blind::einsum_norm;

// Euclidean norm summed in order, as np.linalg.norm and `vectors.norms` sum (the bounds'
// numpy used einsum: `einsum_norm`)
double norm_in_order(const double d[3]) {
  return std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
}

class SelfDistances {
 public:
  SelfDistances(Ints pairs, Doubles radius, Ints body, Ints body_joint, Ints body_field,
                py::list fields)
      : pairs_(pairs), radius_(radius), body_(body), body_joint_(body_joint),
        body_field_(body_field) {
    for (auto item : fields) fields_.push_back(field_of(item.cast<py::tuple>()));
    for (py::ssize_t k = 0; k < body_field_.size(); ++k)
      if (body_field_.data()[k] < 0 || body_field_.data()[k] >= (long long)fields_.size())
        throw std::invalid_argument("SelfDistances: a body key names no field");
  }

  long long keys() const { return pairs_.shape(0) + body_.size(); }

  // lower bounds (m, keys) at configurations with sphere centres (m, spheres, 3) and joint
  // placements (m, joints, 3, 3) and (m, joints, 3)
  Doubles bounds(Doubles centres, Doubles rot, Doubles pos) const {
    const py::ssize_t m = check(centres, rot, pos), k = keys();
    Doubles out({m, static_cast<py::ssize_t>(k)});
    std::vector<double> relative(3 * k);
    for (py::ssize_t c = 0; c < m; ++c)
      fill(centres, rot, pos, c, out.mutable_data(c, 0), relative);
    return out;
  }

  // the (segment, key) whose bound along segment c (configurations c, c + 1) falls below near,
  // in row-major order, and how far the key's relative position moves along it
  py::tuple sweep(Doubles centres, Doubles rot, Doubles pos, double near) const {
    const py::ssize_t m = check(centres, rot, pos), k = keys();
    std::vector<double> bound_a(k), bound_b(k), rel_a(3 * k), rel_b(3 * k), moved_out;
    std::vector<long long> segment, key;
    if (m > 0) fill(centres, rot, pos, 0, bound_a.data(), rel_a);
    for (py::ssize_t c = 0; c + 1 < m; ++c) {
      fill(centres, rot, pos, c + 1, bound_b.data(), rel_b);
      for (py::ssize_t j = 0; j < k; ++j) {
        const double d[3] = {rel_b[3 * j] - rel_a[3 * j], rel_b[3 * j + 1] - rel_a[3 * j + 1],
                             rel_b[3 * j + 2] - rel_a[3 * j + 2]};
        const double moved = einsum_norm(d);
        if (0.5 * (bound_a[j] + bound_b[j] - moved) < near) {
          segment.push_back(c);
          key.push_back(j);
          moved_out.push_back(moved);
        }
      }
      std::swap(bound_a, bound_b);
      std::swap(rel_a, rel_b);
    }
    return py::make_tuple(Ints(segment.size(), segment.data()), Ints(key.size(), key.data()),
                          Doubles(moved_out.size(), moved_out.data()));
  }

  // the contacts of keys (n,) at configurations (n,): distance, relative position, its
  // frame's axes (3, 3), unit normal and the two points; the body fields' distances exact
  // below refine (n,) raised by the sphere's radius (default: all exact)
  py::tuple at(Doubles centres, Doubles rot, Doubles pos, Ints config, Ints key,
               std::optional<Doubles> refine) const {
    const py::ssize_t m = check(centres, rot, pos), n = key.size(), n_pairs = pairs_.shape(0);
    if (config.size() != n || (refine && refine->size() != n))
      throw std::invalid_argument("SelfDistances.at: configs, keys and refine differ in length");
    const long long *cf = config.data(), *ky = key.data();
    for (py::ssize_t i = 0; i < n; ++i)
      if (cf[i] < 0 || cf[i] >= m || ky[i] < 0 || ky[i] >= keys())
        throw std::invalid_argument("SelfDistances.at: a configuration or key out of range");
    const py::ssize_t three = 3;
    Doubles value(n), relative({n, three}), axes({n, three, three}), normal({n, three}),
        point_a({n, three}), point_b({n, three});
    double *v = value.mutable_data(), *rel = relative.mutable_data(), *ax = axes.mutable_data();
    double *nr = normal.mutable_data(), *pa = point_a.mutable_data(), *pb = point_b.mutable_data();
    const double* r = radius_.data();
    const double inf = std::numeric_limits<double>::infinity();
    for (py::ssize_t i = 0; i < n; ++i) {
      const double* centre = centres.data(cf[i], 0, 0);
      double *d = rel + 3 * i, *a = ax + 9 * i, *g = nr + 3 * i;
      if (ky[i] < n_pairs) {
        const long long si = pairs_.data()[2 * ky[i]], sj = pairs_.data()[2 * ky[i] + 1];
        for (int x = 0; x < 3; ++x) {
          pa[3 * i + x] = centre[3 * si + x];
          pb[3 * i + x] = centre[3 * sj + x];
          d[x] = centre[3 * si + x] - centre[3 * sj + x];
        }
        const double dist = norm_in_order(d);
        v[i] = dist - r[si] - r[sj];
        for (int x = 0; x < 9; ++x) a[x] = x % 4 == 0 ? 1.0 : 0.0;
        for (int x = 0; x < 3; ++x) g[x] = d[x] / std::max(dist, 1e-12);
        continue;
      }
      const long long b = ky[i] - n_pairs, s = body_.data()[b], j = body_joint_.data()[b];
      const double* R = rot.data(cf[i], j, 0, 0);
      const double* t = pos.data(cf[i], j, 0);
      const double* c = centre + 3 * s;
      const double w[3] = {c[0] - t[0], c[1] - t[1], c[2] - t[2]};
      for (int x = 0; x < 3; ++x) {
        pa[3 * i + x] = pb[3 * i + x] = c[x];
        d[x] = R[x] * w[0] + R[3 + x] * w[1] + R[6 + x] * w[2];
      }
      std::copy(R, R + 9, a);
      double grad[3];
      const double fine = refine ? refine->data()[i] + r[s] : inf;
      v[i] = fields_[body_field_.data()[b]].query(d, inf, fine, grad) - r[s];
      // the gradient into world axes, summed as einsum("kab,kb->ka") sums
      for (int x = 0; x < 3; ++x)
        g[x] = (R[3 * x] * grad[0] + R[3 * x + 2] * grad[2]) + R[3 * x + 1] * grad[1];
    }
    return py::make_tuple(value, relative, axes, normal, point_a, point_b);
  }

 private:
  py::ssize_t check(const Doubles& centres, const Doubles& rot, const Doubles& pos) const {
    const py::ssize_t m = centres.ndim() == 3 ? centres.shape(0) : -1;
    if (m < 0 || centres.shape(2) != 3 || centres.shape(1) != radius_.size() || rot.ndim() != 4 ||
        rot.shape(0) != m || rot.shape(2) != 3 || rot.shape(3) != 3 || pos.ndim() != 3 ||
        pos.shape(0) != m || pos.shape(1) != rot.shape(1) || pos.shape(2) != 3)
      throw std::invalid_argument("SelfDistances: centres, rotations or positions misshapen");
    return m;
  }

  // one configuration's bounds (keys,) and relative positions (keys, 3): sphere pairs' centre
  // differences, body keys' centres in their body joint's frame
  void fill(const Doubles& centres, const Doubles& rot, const Doubles& pos, py::ssize_t c,
            double* bound, std::vector<double>& relative) const {
    const double* centre = centres.data(c, 0, 0);
    const double* r = radius_.data();
    const long long* pr = pairs_.data();
    const py::ssize_t n_pairs = pairs_.shape(0);
    for (py::ssize_t k = 0; k < n_pairs; ++k) {
      const double* a = centre + 3 * pr[2 * k];
      const double* b = centre + 3 * pr[2 * k + 1];
      double* d = relative.data() + 3 * k;
      for (int x = 0; x < 3; ++x) d[x] = a[x] - b[x];
      bound[k] = einsum_norm(d) - r[pr[2 * k]] - r[pr[2 * k + 1]];
    }
    const long long* bs = body_.data();
    const long long* bj = body_joint_.data();
    const long long* bf = body_field_.data();
    for (py::ssize_t k = 0; k < body_.size(); ++k) {
      const double* R = rot.data(c, bj[k], 0, 0);
      const double* t = pos.data(c, bj[k], 0);
      const double* s = centre + 3 * bs[k];
      const double d[3] = {s[0] - t[0], s[1] - t[1], s[2] - t[2]};
      double* p = relative.data() + 3 * (n_pairs + k);
      for (int a = 0; a < 3; ++a) p[a] = R[a] * d[0] + R[3 + a] * d[1] + R[6 + a] * d[2];
      bound[n_pairs + k] = fields_[bf[k]].lower_bound(p) - r[bs[k]];
    }
  }

  Ints pairs_;
  Doubles radius_;
  Ints body_, body_joint_, body_field_;
  std::vector<Field> fields_;
};

}  // namespace

PYBIND11_MODULE(_self_collision, module) {
  module.doc() = "SelfCollision's lower bounds and contact distances (compiled).";
  py::class_<SelfDistances>(module, "SelfDistances")
      .def(py::init<Ints, Doubles, Ints, Ints, Ints, py::list>())
      .def("bounds", &SelfDistances::bounds, py::arg("centres"), py::arg("rot"), py::arg("pos"))
      .def("sweep", &SelfDistances::sweep, py::arg("centres"), py::arg("rot"), py::arg("pos"),
           py::arg("near"))
      .def("at", &SelfDistances::at, py::arg("centres"), py::arg("rot"), py::arg("pos"),
           py::arg("config"), py::arg("key"), py::arg("refine") = py::none());
}
