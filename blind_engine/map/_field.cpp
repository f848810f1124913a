// DistanceField.query and .sphere_query compiled (blind_engine/map/distance_field.py): numpy's
// per-array passes over the points cost ~0.2 us a point in table reads and ~1.5 us exactly; one
// pass here costs a few tens of ns and ~0.2 us.
#include <pybind11/stl.h>

#include <algorithm>
#include <optional>
#include <stdexcept>
#include <vector>

#include "field.hpp"

namespace {

using blind::Doubles;
using blind::Field;
namespace py = pybind11;

py::tuple query(const Field& field, Doubles points, Doubles near, Doubles refine) {
  auto p = points.unchecked<2>();
  auto n = near.unchecked<1>();
  auto r = refine.unchecked<1>();
  const py::ssize_t k = p.shape(0);
  Doubles value(k), grad({k, static_cast<py::ssize_t>(3)});
  auto v = value.mutable_unchecked<1>();
  auto g = grad.mutable_unchecked<2>();
  for (py::ssize_t i = 0; i < k; ++i) {
    const double q[3] = {p(i, 0), p(i, 1), p(i, 2)};
    double out[3];
    v(i) = field.query(q, n(i), r(i), out);
    for (int a = 0; a < 3; ++a) g(i, a) = out[a];
  }
  return py::make_tuple(value, grad);
}

// DistanceField.sphere_query: sphere k of configuration i reads its group's bound, the group's
// bounding sphere's lower bound less its radius; where that is below near, the query at the
// sphere's centre (near raised by the largest radius among those spheres, refine given per
// sphere or that raised near) less its radius, with its gradient
py::tuple sphere_query(const Field& field, Doubles hubs, Doubles hub_radius, blind::Ints group,
                       Doubles centres, Doubles radius, double near,
                       std::optional<Doubles> refine) {
  const py::ssize_t m = centres.ndim() == 3 ? centres.shape(0) : -1, k = radius.size();
  const py::ssize_t h = hub_radius.size();
  if (m < 0 || centres.shape(1) != k || centres.shape(2) != 3 || hubs.ndim() != 3 ||
      hubs.shape(0) != m || hubs.shape(1) != h || hubs.shape(2) != 3 || group.size() != k ||
      (refine && (refine->ndim() != 2 || refine->shape(0) != m || refine->shape(1) != k)))
    throw std::invalid_argument("sphere_query: hubs, groups, centres, radii or refine misshapen");
  const long long* g = group.data();
  for (py::ssize_t j = 0; j < k; ++j)
    if (g[j] < 0 || g[j] >= h) throw std::invalid_argument("sphere_query: a group out of range");
  Doubles value({m, k}), grad({m, k, static_cast<py::ssize_t>(3)});
  double* v = value.mutable_data();
  double* gr = grad.mutable_data();
  std::fill(gr, gr + 3 * m * k, 0.0);
  const double* r = radius.data();
  std::vector<double> bound(h);
  double largest = -std::numeric_limits<double>::infinity();
  for (py::ssize_t i = 0; i < m; ++i) {
    for (py::ssize_t j = 0; j < h; ++j)
      bound[j] = field.lower_bound(hubs.data(i, j, 0)) - hub_radius.data()[j];
    for (py::ssize_t j = 0; j < k; ++j) {
      v[i * k + j] = bound[g[j]];
      if (v[i * k + j] < near) largest = std::max(largest, r[j]);
    }
  }
  const double raised = near + largest;
  for (py::ssize_t i = 0; i < m; ++i)
    for (py::ssize_t j = 0; j < k; ++j) {
      if (!(v[i * k + j] < near)) continue;
      const double fine = refine ? refine->data(i, j)[0] + r[j] : raised;
      v[i * k + j] = field.query(centres.data(i, j, 0), raised, fine, gr + 3 * (i * k + j)) - r[j];
    }
  return py::make_tuple(value, grad);
}

}  // namespace

PYBIND11_MODULE(_field, module) {
  module.doc() = "DistanceField.query and .sphere_query compiled.";
  py::class_<Field>(module, "Field")
      .def(py::init<Doubles, Doubles, blind::Floats, Doubles, Doubles, blind::Ints, double,
                    double>())
      .def("query", &query, py::arg("points"), py::arg("near"), py::arg("refine"))
      .def("sphere_query", &sphere_query, py::arg("hubs"), py::arg("hub_radius"),
           py::arg("group"), py::arg("centres"), py::arg("radius"), py::arg("near"),
           py::arg("refine") = py::none());
}
