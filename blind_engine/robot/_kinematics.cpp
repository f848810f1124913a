// SphereKinematics.evaluate compiled (blind_engine/robot/kinematics.py): the numpy chain costs
// ~40 array operations a joint whatever the batch, ~1-3 ms a trajectory; here ~1 us a
// configuration.
#include <vector>

#include "chain.hpp"

namespace {

namespace py = pybind11;
using blind::Chain;
using Doubles = Chain::Doubles;
using Ints = Chain::Ints;

// centres (m, s, 3), link centres (m, l, 3), joint rotations (m, j, 3, 3) and positions
// (m, j, 3), linear and angular world Jacobians (m, 3, nv) at configurations (m, nv)
py::tuple evaluate(const Chain& chain, Doubles qs, Ints sphere_joint, Doubles sphere_local,
                   Ints link_joint, Doubles link_local) {
  auto q = qs.unchecked<2>();
  const py::ssize_t m = q.shape(0), nv = q.shape(1), j = chain.joints();
  const py::ssize_t s = sphere_joint.size(), l = link_joint.size();
  Doubles centres({m, s, py::ssize_t(3)}), links({m, l, py::ssize_t(3)});
  Doubles rot({m, j, py::ssize_t(3), py::ssize_t(3)}), pos({m, j, py::ssize_t(3)});
  Doubles jv({m, py::ssize_t(3), nv}), jw({m, py::ssize_t(3), nv});
  double* jv_data = jv.mutable_data();
  double* jw_data = jw.mutable_data();
  std::fill(jv_data, jv_data + m * 3 * nv, 0.0);
  std::fill(jw_data, jw_data + m * 3 * nv, 0.0);
  for (py::ssize_t i = 0; i < m; ++i) {
    double* r = rot.mutable_data(i);
    double* p = pos.mutable_data(i);
    chain.forward(q.data(i, 0), r, p, jv_data + i * 3 * nv, jw_data + i * 3 * nv, nv);
    Chain::place(r, p, sphere_joint.data(), sphere_local.data(), s, centres.mutable_data(i));
    Chain::place(r, p, link_joint.data(), link_local.data(), l, links.mutable_data(i));
  }
  return py::make_tuple(centres, links, rot, pos, jv, jw);
}

}  // namespace

PYBIND11_MODULE(_kinematics, module) {
  module.doc() = "SphereKinematics.evaluate compiled.";
  py::class_<Chain>(module, "Chain")
      .def(py::init<Ints, Doubles, Doubles, Ints, Doubles, py::array_t<bool>>())
      .def("evaluate", &evaluate, py::arg("qs"), py::arg("sphere_joint"), py::arg("sphere_local"),
           py::arg("link_joint"), py::arg("link_local"));
}
