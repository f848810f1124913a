// DistanceField.query compiled (blind_engine/map/distance_field.py): numpy's per-array passes
// over the points cost ~0.2 us a point in table reads and ~1.5 us exactly; one pass here costs
// a few tens of ns and ~0.2 us.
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

}  // namespace

PYBIND11_MODULE(_field, module) {
  module.doc() = "DistanceField.query compiled.";
  py::class_<Field>(module, "Field")
      .def(py::init<Doubles, Doubles, blind::Floats, Doubles, Doubles, blind::Ints, double,
                    double>())
      .def("query", &query, py::arg("points"), py::arg("near"), py::arg("refine"));
}
